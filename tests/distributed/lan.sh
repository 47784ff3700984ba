# Sourced by the tests that need "separate machines": lan_up TAG SUBNET HOST...
# makes one network namespace per host (TAG-HOST, interface eth0 at SUBNET.N/24, a
# multicast route through it, lo up) joined by a Linux bridge in a namespace of its
# own (TAG-sw), so the host's network is untouched; multicast floods to every port
# (no IGMP snooping). lan_down removes them; lan_up arranges it on EXIT. Exits 77
# (ctest: skipped) with the reason when namespaces cannot be made here.
lan_skip() { printf '\n*** SKIPPED: %s ***\n\n' "$*" >&2; exit 77; }

lan_down() {
  local h
  for h in "${LAN_HOSTS[@]}"; do ip netns del "$LAN_TAG-$h" 2>/dev/null || true; done
  ip netns del "$LAN_TAG-sw" 2>/dev/null || true
}

lan_up() {
  LAN_TAG=$1
  local subnet=$2 sw="$1-sw" i=1 h ns
  shift 2
  LAN_HOSTS=("$@")
  [ "$(id -u)" -eq 0 ] || lan_skip "network namespaces need root (run as root, as CI does)"
  ip netns add "$sw" 2>/dev/null || lan_skip "'ip netns add' is not permitted here"
  trap lan_down EXIT
  ip -n "$sw" link add br0 type bridge
  ip -n "$sw" link set br0 type bridge mcast_snooping 0
  ip -n "$sw" link set br0 up
  for h in "${LAN_HOSTS[@]}"; do
    ns="$LAN_TAG-$h"
    ip netns add "$ns"
    ip link add "$LAN_TAG$i" netns "$ns" type veth peer name "p$i" netns "$sw"
    ip -n "$sw" link set "p$i" master br0 up
    ip -n "$ns" link set lo up
    ip -n "$ns" link set "$LAN_TAG$i" name eth0
    ip -n "$ns" addr add "$subnet.$i/24" dev eth0
    ip -n "$ns" link set eth0 up
    # LCM's multicast leaves through the LAN interface, not lo.
    ip -n "$ns" route add 224.0.0.0/4 dev eth0
    i=$((i + 1))
  done
}
