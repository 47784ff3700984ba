#!/usr/bin/env bash
# plant_sim, controller and logger on three "hosts": network namespaces joined by a
# Linux bridge (in a fourth namespace, so the host's own network is untouched), LCM
# over udpm with ttl=1 as across real machines, the loop paced in real time at
# 1 kHz. With --loss P, nftables drops P % of the packets arriving at the
# controller's and the logger's hosts: the loop must complete (a lost sample or
# command makes a late sample: the plant holds the last command and flags it), stay
# within its error bound, and the logger must count exactly the messages missing
# from its log.
#
#   three_hosts.sh BUILD_DIR OUT_DIR PORT [--loss PERCENT]
# Exit 77 (ctest: skipped) when network namespaces cannot be made here, with why.
set -euo pipefail
build=$1 out=$2 port=$3
loss=0
[ "${4:-}" = "--loss" ] && loss=$5
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
py="$root/.venv/bin/python"
tag="pea$$"
hosts=(plant ctrl log)

# shellcheck source=lan.sh
. "$here/lan.sh"
lan_up "$tag" 10.231.0 "${hosts[@]}"
if [ "$loss" != 0 ]; then
  for h in ctrl log; do
    ip netns exec "$tag-$h" nft -f - <<NFT || lan_skip "nftables is not usable here"
table inet pea_loss {
  chain input {
    type filter hook input priority 0; policy accept;
    iifname "eth0" udp dport $port numgen random mod 100 < $loss drop
  }
}
NFT
  done
fi
echo "distributed: hosts ${hosts[*]} on bridge br0 (namespaces $tag-*), loss ${loss} %"

mkdir -p "$out"
log="$out/distributed-loss$loss.lcmlog"
# SCHED_FIFO where permitted (root here, as on a HIL host set up by ./hil doctor's
# advice): the 1 kHz loop then keeps its deadlines on a busy machine.
rt=""
chrt -f 10 true 2>/dev/null && rt="--rt-priority 10"
# Real time: plant_sim paces the loop at 1 kHz on its own clock, as on real hosts.
# Losses are judged by check_log.py below, to this test's bounds: run_loop only reports them.
PYTHONPATH="$build/python" "$py" "$root/tools/run_loop.py" --build "$build" --log "$log" --quiet --accept-loss \
  --config "$here/realtime_1khz.ini" --lcm-url "udpm://239.255.76.67:$port?ttl=1" \
  --netns "$tag-plant" "$tag-ctrl" "$tag-log" $rt
check=(--max-error-um "${PEA_DISTRIBUTED_MAX_ERROR_UM:-12}" --settle-s 1.0 --stall-window-s 0.15)
# Even without nftables, veth and bridge queues may drop a datagram when the two
# cores are busy: tolerated up to 2 %, each one accounted.
if [ "$loss" != 0 ]; then check+=(--lossy); else check+=(--tolerate-loss-percent 2); fi
PYTHONPATH="$build/python" "$py" "$root/tests/integration/check_log.py" "$log" "${check[@]}"
