#!/usr/bin/env bash
# Checks the contract of run_in_vcan.sh itself, from the outside (runs on the
# host, not inside): the exit code comes back unchanged, stdout and stderr
# reach the caller's stdout and stderr separately, arguments with spaces and
# quotes survive, PEA_VCAN_PASS_ENV variables are passed, the command runs in
# the caller's working directory and can write there, and vcan0 is up; in the VM,
# a boot that does not finish in time is retried, then reported.
# Exits 77 (skip) when run_in_vcan.sh cannot provide vcan at all.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)
fail() { echo "runner_contract_test: FAIL: $*" >&2; exit 1; }

work=$(mktemp -d "$PWD/contract.XXXXXX")
trap 'rm -rf "$work"' EXIT
cd "$work"

# shellcheck disable=SC2016  # single quotes on purpose: expands inside
# What runs inside. It gets two awkward arguments and must see them intact.
inner='
set -eu
[ "$1" = "two words" ] || { echo "arg1 mangled: [$1]" >&2; exit 90; }
[ "$2" = "it'"'"'s \"q\" \$HOME" ] || { echo "arg2 mangled: [$2]" >&2; exit 91; }
[ "${PEA_CONTRACT_VAR-unset}" = "a b;c" ] || { echo "PEA_CONTRACT_VAR not passed: [${PEA_CONTRACT_VAR-unset}]" >&2; exit 92; }
[ "$(pwd -P)" = "$EXPECT_CWD" ] || { echo "cwd is $(pwd -P), expected $EXPECT_CWD" >&2; exit 93; }
ip link show vcan0 | grep -q ",UP" || { echo "vcan0 not up" >&2; exit 94; }
echo written-inside >out.txt
echo "OUT-MARK mode=$PEA_VCAN_MODE"
echo "ERR-MARK" >&2
exit 42
'

rc=0
PEA_CONTRACT_VAR="a b;c" EXPECT_CWD="$work" PEA_VCAN_PASS_ENV="PEA_CONTRACT_VAR,EXPECT_CWD" \
    "$HERE/run_in_vcan.sh" bash -c "$inner" inner "two words" "it's \"q\" \$HOME" \
    >stdout.txt 2>stderr.txt || rc=$?

echo "--- stdout:"; cat stdout.txt
echo "--- stderr:"; cat stderr.txt
echo "---"
[[ $rc != 77 ]] || { echo "runner_contract_test: SKIP: run_in_vcan.sh cannot provide vcan here"; exit 77; }
[[ $rc == 42 ]] || fail "exit code $rc, expected 42 (see stderr above)"
grep -q '^OUT-MARK mode=\(netns\|vm\)$' stdout.txt || fail "command's stdout did not reach stdout"
! grep -q 'ERR-MARK' stdout.txt || fail "command's stderr leaked into stdout"
grep -q '^ERR-MARK$' stderr.txt || fail "command's stderr did not reach stderr"
! grep -q 'OUT-MARK' stderr.txt || fail "command's stdout leaked into stderr"
grep -q '^vcan: running in \(netns\|qemu VM (TCG)\)$' stderr.txt || fail "run_in_vcan.sh did not say which mode it used"
[[ "$(cat out.txt 2>/dev/null)" == written-inside ]] || fail "file written in the working dir did not appear on the host"

# A command that does not exist must fail fast with 127, not boot a VM.
rc=0
"$HERE/run_in_vcan.sh" /nonexistent/pea-no-such-command 2>/dev/null || rc=$?
[[ $rc == 127 ]] || fail "missing command gave exit $rc, expected 127"

# In the VM: the boot watchdog. A VM not booted within PEA_VCAN_BOOT_TIMEOUT is killed
# and booted again, PEA_VCAN_BOOT_ATTEMPTS times in all, then 124 (1 s: too short for
# any TCG boot, ~8 s here, so both attempts time out).
if grep -q '^vcan: running in qemu VM (TCG)$' stderr.txt; then
    rc=0
    PEA_VCAN_MODE=vm PEA_VCAN_BOOT_TIMEOUT=1 PEA_VCAN_BOOT_ATTEMPTS=2 "$HERE/run_in_vcan.sh" true \
        2>watchdog.txt || rc=$?
    cat watchdog.txt
    [[ $rc == 124 ]] || fail "a VM that did not boot in time gave exit $rc, expected 124"
    [[ $(grep -c 'did not boot within 1s' watchdog.txt) == 2 ]] || fail "expected two boot timeouts"
    grep -q 'attempt 2 of 2' watchdog.txt || fail "no second boot attempt"
    grep -q 'did not boot in 2 attempt' watchdog.txt || fail "no final boot error"
fi

echo "runner_contract_test: OK"
