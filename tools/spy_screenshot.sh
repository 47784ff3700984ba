#!/usr/bin/env bash
# Takes docs/lcm-spy.png: lcm-spy (with the pea types jar) watching a demo run,
# in a virtual X server (Xvfb). Installs xvfb and imagemagick if missing.
#   tools/spy_screenshot.sh [OUTPUT.png]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
png=${1:-$root/docs/lcm-spy.png}
build="${PEA_BUILD_DIR:-$root/build}"
for p in xvfb imagemagick x11-apps; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' \
    || DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "$p" >/dev/null
done
"$root/tools/setup.sh"
display=:77
url="udpm://239.255.76.67:7790?ttl=0"
Xvfb "$display" -screen 0 1280x800x24 >/dev/null 2>&1 &
xvfb=$!
work=$(mktemp -d)
trap 'kill $xvfb $spy 2>/dev/null || true; rm -rf "$work"' EXIT
sleep 1
DISPLAY=$display CLASSPATH="$build/pea_types.jar" "$root/.venv/bin/lcm-spy" --lcm-url="$url" >/dev/null 2>&1 &
spy=$!
sleep 4
# A 20 s run, so the channels are busy when the picture is taken.
PYTHONPATH="$build/python" "$root/.venv/bin/python" "$root/tools/run_loop.py" --build "$build" \
  --log "$work/run.lcmlog" --duration-s 20 --lcm-url "$url" --quiet &
run=$!
sleep 8
DISPLAY=$display import -window root -crop 800x600+0+0 +repage "$png"
wait $run || true
echo "screenshot: $png"
