#!/usr/bin/env python3
"""tools/report.py's run_graph: the lowest priority first, then the order given; the
tasks a task returns run too; every task runs once; an exception reaches the caller."""
import os
import sys
import threading

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import report  # noqa: E402

failed = []


def check(ok, what):
    print(f"{'ok' if ok else 'FAILED'}: {what}")
    if not ok:
        failed.append(what)


# One worker: the order is fixed. i1 unblocks f1 (a fit, priority 0), f1 unblocks t1 (a
# tracking run, 2, queued after n1 which was given first); i2 (1) runs before n1 and t1.
order = []


def task(name, then=()):
    def fn():
        order.append(name)
        return list(then)
    return fn


t1 = (report.PRIORITY_TRACK, task("t1"))
f1 = (report.PRIORITY_FIT, task("f1", [t1]))
report.run_graph(1, [(report.PRIORITY_IDENT, task("i1", [f1])), (report.PRIORITY_IDENT, task("i2")),
                     (report.PRIORITY_TRACK, task("n1"))])
check(order == ["i1", "f1", "i2", "n1", "t1"], f"one worker runs i1 f1 i2 n1 t1 (ran {' '.join(order)})")

# Two workers, 200 tasks in chains of 4: each runs once, never more than 2 at a time.
lock, running, peak, ran = threading.Lock(), [0], [0], []


def chain(name, depth):
    def fn():
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        sum(range(2000))
        with lock:
            running[0] -= 1
            ran.append(name)
        return [(depth % 3, chain(f"{name}.{depth}", depth + 1))] if depth < 3 else []
    return fn


report.run_graph(2, [(report.PRIORITY_IDENT, chain(str(i), 0)) for i in range(50)])
check(len(ran) == 200 and len(set(ran)) == 200, f"two workers ran each of 200 chained tasks once (ran {len(ran)}, "
                                                f"{len(set(ran))} distinct)")
check(peak[0] <= 2, f"never more than 2 at a time (peak {peak[0]})")


def boom():
    raise RuntimeError("fit exploded")


try:
    report.run_graph(2, [(0, boom), (1, task("after"))])
    check(False, "an exception in a task reaches the caller (none raised)")
except RuntimeError as err:
    check(str(err) == "fit exploded", f"an exception in a task reaches the caller ({err})")

print("all checks passed" if not failed else f"{len(failed)} check(s) FAILED")
sys.exit(1 if failed else 0)
