#!/usr/bin/env bash
# run_scenario.sh RUN_IN_VCAN CMD...: runs the vcan scenario and leaves a marker for
# the checks: $PEA_VCAN_OUT/skipped when run_in_vcan.sh skipped (exit 77), so they
# skip too instead of failing on missing files.
set -u
out=${PEA_VCAN_OUT:?}
rm -rf "$out"
mkdir -p "$out"
"$@"
rc=$?
if [[ $rc == 77 ]]; then
    touch "$out/skipped"
fi
exit $rc
