#!/usr/bin/env python3
"""Judges forged_netns.sh: what the attacker sent (attacker.json), what the plant
counted (the last PEA_TRUTH and run_complete, recorded by the controller in
legit.json) and what it printed. Passes when no forged or replayed command was
accepted and at least --min-rejected were rejected, each kind counted."""
import argparse
import json
import re
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--legit", required=True)
    ap.add_argument("--attacker", required=True)
    ap.add_argument("--plant-stderr", required=True)
    ap.add_argument("--legit-V", type=float, required=True)
    ap.add_argument("--min-rejected", type=int, required=True)
    ap.add_argument("--lost", type=int, required=True,
                    help="datagrams the kernel dropped on the rig host and the LAN during the run "
                         "(UDP receive errors, interface drops): an upper bound of what never reached the plant")
    args = ap.parse_args()
    legit = json.load(open(args.legit))
    att = json.load(open(args.attacker))
    stderr = open(args.plant_stderr).read()
    fails = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            fails.append(what)

    sent = att["sent"]
    t = legit["truth"] or {}
    m = re.search(r"(\d+) signed commands accepted; rejected: (\d+) unsigned, (\d+) bad MAC, (\d+) replayed, "
                  r"(\d+) short", stderr)
    check(m is not None, "plant_sim prints its authentication counts")
    accepted, unsigned, bad_mac, replayed, short = map(int, m.groups()) if m else (0, 0, 0, 0, 0)
    rejected = unsigned + bad_mac + replayed + short
    print(f"     attacker sent {att['total']}: {sent}")
    print(f"     controller sent {legit['sent']} signed commands; plant accepted {accepted}, rejected {rejected} "
          f"({unsigned} unsigned, {bad_mac} bad MAC, {replayed} replayed, {short} short)")
    print(f"     PEA_TRUTH at sample {t.get('sample_index')}: auth_unsigned {t.get('auth_unsigned')}, "
          f"auth_bad_mac {t.get('auth_bad_mac')}, auth_replayed {t.get('auth_replayed')}")
    print(f"     amplifier: max {legit['max_amp_V']:.3f} V, last {legit['last_amp_V']} V")
    check(legit["complete"] is not None, "the plant completed its run")
    check(att["total"] >= args.min_rejected, f"the attacker sent {att['total']} >= {args.min_rejected}")
    check(accepted <= legit["sent"], f"accepted {accepted} <= {legit['sent']} sent by the controller: "
          f"no forged or replayed command accepted")
    check(accepted >= 0.9 * legit["sent"], f"accepted {accepted} >= 90 % of the controller's {legit['sent']}")
    check(rejected >= args.min_rejected, f"rejected {rejected} >= {args.min_rejected}")
    # Each kind, counted where it belongs: never more than were sent of it, and fewer
    # only by datagrams the kernel says it dropped (which are too few to hide a kind).
    lost = args.lost
    print(f"     kernel drops during the run (rig UDP receive errors + LAN interface drops): {lost}")
    check(lost <= 0.05 * att["total"], f"{lost} datagrams dropped <= 5 % of the attack: the counts can be judged")
    for name, got, want in (("unsigned", unsigned, sent["unsigned"]),
                            ("bad MAC (other key + altered)", bad_mac, sent["other_key"] + sent["altered"]),
                            ("replayed (newest + 50 back)", replayed, sent["replayed"] + sent["replayed_old"])):
        check(want - lost <= got <= want, f"{name}: {got} counted of {want} sent ({lost} dropped on the way)")
    check(t.get("auth_required") == 1, "PEA_TRUTH says authentication is required")
    check(t.get("auth_unsigned", -1) <= unsigned and t.get("auth_unsigned", -1) >= 0.9 * unsigned,
          "PEA_TRUTH carries the counts (last sample before the final ones)")
    check(legit["max_amp_V"] <= args.legit_V + 0.5, f"amplifier never above {args.legit_V} V "
          f"(max {legit['max_amp_V']:.3f} V; the forged ones asked 140 V)")
    check(legit["last_amp_V"] is not None and abs(legit["last_amp_V"] - args.legit_V) < 0.5,
          f"amplifier at the controller's {args.legit_V} V at the end")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
