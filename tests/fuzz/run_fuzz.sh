#!/usr/bin/env bash
# Builds the libFuzzer targets with clang, ASan and UBSan in a build tree of their
# own, and runs each for a bounded time on its seed corpus (tests/fuzz/corpus/).
# A crash, leak or sanitizer report fails the run; its input is kept under
# BUILD/artifacts/ for reproduction (run the target with that file as argument).
#
#   run_fuzz.sh BUILD_DIR SECONDS_PER_TARGET LCM_DIR      (ctest: label fuzz, short)
# A longer campaign: run_fuzz.sh /tmp/fuzz 3600 "$LCM_DIR"  (an hour per target)
set -euo pipefail
build=$1 seconds=$2 lcm_dir=$3
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
cc=$(command -v clang-14 || command -v clang || true)
cxx=$(command -v clang++-14 || command -v clang++ || true)
if [ -z "$cc" ] || [ -z "$cxx" ]; then
  printf '\n*** SKIPPED: no clang (apt-get install clang-14 libclang-rt-14-dev) ***\n\n' >&2
  exit 77
fi
if [ ! -f "$build/build.ninja" ]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPEA_FUZZ=ON \
    -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" -Dlcm_DIR="$lcm_dir" \
    -DPEA_PYTHON="$root/.venv/bin/python" >"$build.configure.log" 2>&1 \
    || { cat "$build.configure.log"; exit 1; }
fi
targets=$(cd "$here" && ls fuzz_*.c | sed 's/\.c$//')
built=()
for t in $targets; do
  if cmake --build "$build" --target "$t" >"$build/$t.build.log" 2>&1; then
    built+=("$t")
  else
    echo "FAIL $t does not build:"; tail -20 "$build/$t.build.log"; exit 1
  fi
done
mkdir -p "$build/artifacts"
passed=0 failed=0
for t in "${built[@]}"; do
  work="$build/corpus-work/$t"
  mkdir -p "$work" "$here/corpus/$t"
  # New interesting inputs go to the work folder; the committed seeds stay as they are.
  if ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
     "$build/tests/fuzz/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
       -artifact_prefix="$build/artifacts/$t-" "$work" "$here/corpus/$t" >"$build/$t.log" 2>&1; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$build/$t.log" | grep -o '[0-9]*$' || echo "?")
    cov=$(grep -o 'cov: [0-9]*' "$build/$t.log" | tail -1 || true)
    echo "ok   $t: $runs inputs in ${seconds} s, $cov, no crash"
    passed=$((passed + 1))
  else
    echo "FAIL $t: see $build/$t.log; inputs in $build/artifacts/"
    grep -E 'ERROR|SUMMARY|runtime error' "$build/$t.log" | head -5
    failed=$((failed + 1))
  fi
done
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
