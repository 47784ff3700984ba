#!/usr/bin/env bash
# cmake --install into a fresh prefix, then configure, build and run a downstream
# project against it with find_package(pea_hil).
#   install_and_consume.sh BUILD_DIR LCM_DIR
set -euo pipefail
build=$1 lcm_dir=$2
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" >"$work/install.log"
for f in bin/plant_sim bin/controller bin/logger include/pea/pea_sensor_t.h include/pea/pea_node.h \
         share/java/pea_types.jar lib/python3/dist-packages/pea/sensor_t.py \
         lib/cmake/pea_hil/pea_hilConfig.cmake share/pea_hil/config/actuators/apa230l.ini; do
  [ -e "$work/prefix/$f" ] || { echo "FAIL: $f not installed"; exit 1; }
done
cmake -S "$here" -B "$work/build" -G Ninja -DCMAKE_PREFIX_PATH="$work/prefix" -Dlcm_DIR="$lcm_dir" >"$work/configure.log" \
  || { cat "$work/configure.log"; exit 1; }
cmake --build "$work/build" >"$work/build.log" || { cat "$work/build.log"; exit 1; }
"$work/build/consumer"
# The installed binary runs (to a file: "| head -1" would end it with SIGPIPE, exit 141).
"$work/prefix/bin/plant_sim" --help >"$work/help.txt"
head -1 "$work/help.txt"
