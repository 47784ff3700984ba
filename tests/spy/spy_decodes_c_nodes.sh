#!/usr/bin/env bash
# Starts the Java check (lcm-spy's type database + our types jar), then a short
# closed loop of the C nodes (real time, 1 kHz) on the same LCM URL; the check's
# verdict is the result. With CHANNELS (default 1) the loop runs that many channels
# ([plant] and [controller] channels), channel i's reference OFFSET_S ahead.
#   spy_decodes_c_nodes.sh BUILD_DIR CLASSPATH PORT [CHANNELS OFFSET_S]
set -euo pipefail
build=$1 classpath=$2 port=$3 channels=${4:-1} offset_s=${5:-0}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
url="udpm://239.255.76.67:$port?ttl=0"
out=$(mktemp -d)
trap 'rm -rf "$out"; kill $(jobs -p) 2>/dev/null || true' EXIT
printf '[plant]\nchannels = %s\n[controller]\nchannels = %s\nchannel_time_offset_s = %s\n' \
  "$channels" "$channels" "$offset_s" >"$out/channels.ini"
java -Djava.net.preferIPv4Stack=true -cp "$classpath" SpyDecodeCheck "$url" 60 1e-3 "$channels" "$offset_s" \
  >"$out/java.txt" 2>&1 &
java_pid=$!
for _ in $(seq 100); do grep -q ready "$out/java.txt" && break; sleep 0.1; done
grep -q ready "$out/java.txt" || { cat "$out/java.txt"; echo "the Java check did not start"; exit 1; }
# In real time at 1 kHz, as a user watches a run live: a lockstep loop runs several
# times faster than real time, faster than a passive Java listener keeps up with.
PYTHONPATH="$build/python" "$root/.venv/bin/python" "$root/tools/run_loop.py" --build "$build" \
  --log "$out/run.lcmlog" --config "$root/tests/distributed/realtime_1khz.ini" --config "$out/channels.ini" --duration-s 0.5 \
  --lcm-url "$url" --quiet
rc=0
wait "$java_pid" || rc=$?
cat "$out/java.txt"
exit "$rc"
