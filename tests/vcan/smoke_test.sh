#!/usr/bin/env bash
# Smoke test of the vcan environment. Meant to run INSIDE run_in_vcan.sh:
#   tests/vcan/run_in_vcan.sh tests/vcan/smoke_test.sh
# Checks that vcan0 exists and is up, then sends a frame with cansend and checks
# that candump received exactly that frame (interface, ID and data).
set -euo pipefail

IFACE=${VCAN_SMOKE_IFACE:-vcan0}
FRAME="123#DEADBEEF"
fail() { echo "smoke_test: FAIL: $*" >&2; exit 1; }

for t in ip cansend candump timeout; do
    command -v "$t" >/dev/null || fail "'$t' not found in PATH (install can-utils / iproute2 / coreutils)"
done

# 1. the interface is there, is a vcan, and is administratively up.
info=$(ip -d link show dev "$IFACE" 2>&1) || fail "no interface $IFACE: $info"
[[ "$info" == *"link/can"* ]] || fail "$IFACE is not a CAN interface: $info"
flags=$(sed -n '1s/.*<\([^>]*\)>.*/\1/p' <<<"$info")
[[ ",$flags," == *",UP,"* ]] || fail "$IFACE is not up (flags: $flags)"

# 2. frame round trip. candump may not have bound its socket yet when we first
# send, so keep sending (the frame is identical each time) until candump has
# taken one frame (-n 1) and exited, or give up. timeout bounds the whole test.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
timeout 30 candump -L -n 1 "$IFACE" >"$tmp/dump" 2>"$tmp/dump.err" &
dump_pid=$!
for _ in $(seq 1 100); do
    cansend "$IFACE" "$FRAME" || fail "cansend $IFACE $FRAME failed"
    sleep 0.2
    kill -0 "$dump_pid" 2>/dev/null || break
done
dump_rc=0
wait "$dump_pid" || dump_rc=$?
[[ $dump_rc == 0 ]] || fail "candump exited with $dump_rc (124 = received nothing in 30 s): $(cat "$tmp/dump.err")"

# 3. contents: candump -L prints "(SEC.USEC) IFACE ID#DATA", one line per frame.
got=$(cat "$tmp/dump")
lines=$(wc -l <"$tmp/dump")
[[ $lines == 1 ]] || fail "expected exactly 1 frame from candump -n 1, got $lines lines: '$got'"
if [[ ! "$got" =~ ^\([0-9]+\.[0-9]+\)\ $IFACE\ ([0-9A-F]+#[0-9A-F]*)$ ]]; then
    fail "unexpected candump output: '$got'"
fi
[[ "${BASH_REMATCH[1]}" == "$FRAME" ]] || fail "received frame ${BASH_REMATCH[1]}, sent $FRAME"

echo "smoke_test: OK: $IFACE up, frame $FRAME sent and received (${PEA_VCAN_MODE:-unknown} mode)"
