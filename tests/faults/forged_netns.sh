#!/usr/bin/env bash
# Forged and replayed commands from another host: plant_sim (real time, 1 kHz, with
# a key) and a signing controller (auth_peers.py legit) on host "rig"; an attacker
# (auth_peers.py attacker) on host "lan": network namespaces joined by a Linux bridge
# (as tests/distributed/three_hosts.sh), LCM udpm ttl=1. The attacker sends at least
# 12,000 unsigned, wrongly keyed, altered and replayed commands at 140 V while the
# controller commands 20 V. check_forged.py: none accepted (the plant's accepted count
# is at most what the controller sent, its amplifier never above 20 V), at least
# 10,000 rejected and counted by kind in PEA_TRUTH.
#
#   forged_netns.sh BUILD_DIR OUT_DIR PORT
# Exit 77 (ctest: skipped) when network namespaces cannot be made here, with why.
set -euo pipefail
build=$1 out=$2 port=$3
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
py="$root/.venv/bin/python"
tag="pf$$"
hosts=(rig lan)
url="udpm://239.255.76.67:$port?ttl=1&recv_buf_size=4194304"  # every node, the Python peers too: room for a stall under the flood

pids=()
stop_pids() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
# shellcheck source=../distributed/lan.sh
. "$here/../distributed/lan.sh"
lan_up "$tag" 10.232.0 "${hosts[@]}"
trap 'stop_pids; lan_down' EXIT
echo "faults: hosts ${hosts[*]} on bridge br0 (namespaces $tag-*)"

mkdir -p "$out"
keydir=$(mktemp -d)
key="$keydir/command.key"
"$root/tools/keygen.sh" "$key" >/dev/null
export PYTHONPATH="$build/python"
rm -f "$out/legit.json" "$out/legit.json.ready" "$out/attacker.json"
ip netns exec "$tag-rig" "$py" "$here/auth_peers.py" legit --lcm-url "$url" --key-file "$key" \
  --voltage 20 --out "$out/legit.json" --timeout-s 40 &
legit_pid=$!; pids+=($legit_pid)
for _ in $(seq 100); do [ -e "$out/legit.json.ready" ] && break; sleep 0.05; done
ip netns exec "$tag-lan" "$py" "$here/auth_peers.py" attacker --lcm-url "$url" \
  --voltage 140 --count 12000 --rate-per-s 4000 --out "$out/attacker.json" --timeout-s 30 &
attacker_pid=$!; pids+=($attacker_pid)
# Datagrams lost on the way (a receive buffer full while the plant was descheduled,
# an interface queue): the kernel's own counters, before and after, so the per-kind
# counts are judged against what reached the plant's host, not assumed lossless.
ns_drops() {  # the rig's UDP receive-buffer and memory drops (RcvbufErrors, MemErrors: not
  # InErrors, which also counts what the nodes' channel filters drop on purpose) + every
  # interface's drops in the LAN
  local n=0 ns v
  v=$(ip netns exec "$tag-rig" awk '/^Udp:/ && $2 ~ /^[0-9]+$/ {print $6 + $10}' /proc/net/snmp)
  n=$((n + v))
  for ns in "$tag-rig" "$tag-lan" "$tag-sw"; do
    v=$(ip netns exec "$ns" sh -c 'cat /sys/class/net/*/statistics/rx_dropped /sys/class/net/*/statistics/tx_dropped' |
        awk '{s += $1} END {print s + 0}')
    n=$((n + v))
  done
  echo "$n"
}
drops_before=$(ns_drops)
rt=""
chrt -f 10 true 2>/dev/null && rt="--rt-priority 10"
ip netns exec "$tag-rig" "$build/plant_sim/plant_sim" --lcm-url "$url" --key-file "$key" \
  --config "$root/tests/distributed/realtime_1khz.ini" --duration-s 6 --wait-for "" \
  --on-command-timeout hold $rt 2> "$out/plant.stderr" || { cat "$out/plant.stderr" >&2; exit 1; }
cat "$out/plant.stderr" >&2
wait "$attacker_pid" || echo "attacker exited $?" >&2
wait "$legit_pid" || echo "legit exited $?" >&2
drops=$(( $(ns_drops) - drops_before ))
rm -rf "$keydir"
"$py" "$here/check_forged.py" --legit "$out/legit.json" --attacker "$out/attacker.json" \
  --plant-stderr "$out/plant.stderr" --legit-V 20 --min-rejected 10000 --lost "$drops"
