#!/usr/bin/env bash
# Set-up for pea-hil on Debian 12: Debian packages, a project-local Python venv
# with lcm==1.5.3, and a CMake build. Idempotent: each step checks first and is
# skipped when nothing is missing. Every failure names the step and the command.
#
#   tools/setup.sh            packages + venv + configure + build
#   PEA_WERROR=1 tools/setup.sh   same, warnings are errors (CI)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
build="${PEA_BUILD_DIR:-$root/build}"

# Debian packages the build and the tests need (see docs/architecture.md, Dependencies).
debian_packages=(
  build-essential cmake ninja-build pkg-config git
  python3 python3-venv python3-pip
  libsundials-dev libnlopt-dev libeigen3-dev libcmocka-dev libsodium-dev
  clang-14 libclang-rt-14-dev libomp-14-dev
  libglib2.0-0 libzip-dev libexpat1-dev
  can-utils iproute2 qemu-system-x86 busybox-static nftables kmod cpio
)
# Python packages of the venv (lcm brings liblcm, lcm-gen, lcm-spy, lcm-logger; fmpy the
# FMI headers fmi/ builds with, and the FMU checks of tests/fmi).
python_packages=(lcm==1.5.3 numpy matplotlib cantools==45.1.0 canopen==2.4.1
  mcap==1.6.0 pyarrow==26.0.1 scipy==1.17.1 foxglove-sdk==0.30.3 websockets==17.4
  fmpy==0.3.32 jax==0.10.2 jaxlib==0.10.2 optax==0.2.9)

step() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }
fail() { printf '\033[31m[setup] FAILED:\033[0m %s\n' "$*" >&2; exit 1; }

missing_debian_packages() {
  local p
  # A JDK for the types jar (lcm-spy): any javac 17+ will do.
  command -v javac >/dev/null || printf '%s\n' default-jdk-headless
  for p in "${debian_packages[@]}"; do
    dpkg-query -W -f='${Status}\n' "$p" 2>/dev/null | grep -q '^install ok installed$' \
      || printf '%s\n' "$p"
  done
}

install_debian_packages() {
  local missing
  mapfile -t missing < <(missing_debian_packages)
  [ "${#missing[@]}" -eq 0 ] && return 0
  step "installing Debian packages: ${missing[*]}"
  local sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  command -v apt-get >/dev/null || fail "apt-get not found: install by hand: ${missing[*]}"
  # Wait for another apt (an unattended upgrade, a parallel set-up) rather than fail.
  local apt=(apt-get -o DPkg::Lock::Timeout=600 -q)
  $sudo "${apt[@]}" update >/tmp/pea-setup-apt.log 2>&1 \
    || fail "'apt-get update' (log: /tmp/pea-setup-apt.log)"
  DEBIAN_FRONTEND=noninteractive $sudo "${apt[@]}" install -y --no-install-recommends \
    "${missing[@]}" >>/tmp/pea-setup-apt.log 2>&1 \
    || fail "'apt-get install ${missing[*]}' (log: /tmp/pea-setup-apt.log; try each package to see which one)"
}

# The wanted packages that the venv lacks (absent, or another version than pinned), asked
# of the venv's own metadata: a list stamp would reinstall everything, or miss a package
# removed by hand.
missing_python_packages() {
  "$venv/bin/python" - "${python_packages[@]}" <<'PY'
import sys
from importlib import metadata
for spec in sys.argv[1:]:
    name, _, version = spec.partition("==")
    try:
        have = metadata.version(name)
    except metadata.PackageNotFoundError:
        have = None
    if have is None or (version and have != version):
        print(spec)
PY
}

setup_venv() {
  if [ ! -x "$venv/bin/python" ]; then
    step "creating Python venv $venv"
    python3 -m venv "$venv" || fail "'python3 -m venv $venv' (is python3-venv installed?)"
  fi
  local missing
  mapfile -t missing < <(missing_python_packages) || fail "asking $venv/bin/python for its packages"
  [ "${#missing[@]}" -eq 0 ] && return 0
  step "installing into the Python venv: ${missing[*]}"
  "$venv/bin/pip" install -q --disable-pip-version-check "${missing[@]}" \
    || fail "'$venv/bin/pip install ${missing[*]}'"
}

configure_and_build() {
  mkdir -p "$build"
  local lcm_dir
  lcm_dir=$("$venv/bin/python" -c 'import lcm, os; print(os.path.join(os.path.dirname(os.path.dirname(lcm.__file__)), "lib", "lcm", "cmake"))') \
    || fail "locating lcmConfig.cmake in the venv"
  [ -f "$lcm_dir/lcmConfig.cmake" ] || fail "lcmConfig.cmake not found in $lcm_dir"
  local werror=OFF
  [ "${PEA_WERROR:-0}" = 1 ] && werror=ON
  if [ ! -f "$build/build.ninja" ] || [ "$(cat "$build/.pea-werror" 2>/dev/null)" != "$werror" ]; then
    step "configuring CMake in $build (warnings as errors: $werror)"
    cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -Dlcm_DIR="$lcm_dir" -DPEA_PYTHON="$venv/bin/python" -DPEA_WERROR="$werror" >"$build/configure.log" 2>&1 \
      || { cat "$build/configure.log" >&2; fail "'cmake -S $root -B $build' (log: $build/configure.log)"; }
    printf '%s' "$werror" >"$build/.pea-werror"
  fi
  cmake --build "$build" >"$build/build.log" 2>&1 \
    || { tail -n 60 "$build/build.log" >&2; fail "'cmake --build $build' (log: $build/build.log)"; }
}

prefetch_vcan_vm() {
  # The Debian kernel with vcan that the vcan tests boot under qemu when the host
  # kernel has no CAN (tests/vcan/README.md). Quick when already cached.
  bash "$root/tests/vcan/setup_vm_deps.sh" >/tmp/pea-setup-vcan.log 2>&1 \
    || fail "'bash tests/vcan/setup_vm_deps.sh' (log: /tmp/pea-setup-vcan.log)"
}

install_debian_packages
setup_venv
# The key that signs commands (controller) and checks them (plant_sim, daq_bridge):
# made once, mode 0600, kept when it exists.
"$root/tools/keygen.sh" >/dev/null || fail "'tools/keygen.sh' (the command key)"
prefetch_vcan_vm
configure_and_build
