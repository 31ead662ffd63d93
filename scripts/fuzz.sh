#!/usr/bin/env bash
# Fuzzes every file parser with libFuzzer (clang, ASan + UBSan) for SECONDS
# each (default 60) and prints a table. Inputs that crash are copied into
# src/diffustereo/fuzz/regressions/<target>/, where fuzz_test replays them
# from then on; the script then exits 1.
# Usage: bash scripts/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
all=(cameras_json colmap_text npy ply obj model_file)
targets=("$@")
((${#targets[@]})) || targets=("${all[@]}")

bash scripts/setup.sh --deps-only
need=()
command -v clang++ >/dev/null || need+=(clang)
ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a \
  >/dev/null 2>&1 || need+=(libclang-rt-dev)
if ((${#need[@]})); then
  echo "fuzz: installing ${need[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq \
    --no-install-recommends "${need[@]}" >/dev/null
fi

BUILD=build-fuzz
mkdir -p "$BUILD"
if [ ! -f "$BUILD/build.ninja" ]; then
  CC=clang CXX=clang++ cmake -S . -B "$BUILD" -G Ninja \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDIFFUSTEREO_FUZZ=ON \
    >"$BUILD/configure.log" 2>&1 || { cat "$BUILD/configure.log" >&2; exit 1; }
fi
cmake --build "$BUILD" -j "$(nproc)" >"$BUILD/build.log" 2>&1 ||
  { grep -E "error" -A3 "$BUILD/build.log" | head -40 >&2; exit 1; }

src=src/diffustereo/fuzz
export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=0
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
printf "%-13s %8s %10s %8s %6s %7s %s\n" target seconds execs exec/s cov corpus result
status=0
for t in "${targets[@]}"; do
  work="$BUILD/corpus/$t"
  artifacts="$BUILD/artifacts/$t"
  mkdir -p "$work" "$artifacts" "$src/regressions/$t"
  log="$BUILD/$t.log"
  set +e
  "$BUILD/bin/fuzz_$t" "$work" "$src/corpus/$t" "$src/regressions/$t" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=8192 \
    -artifact_prefix="$artifacts/" -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o "stat::number_of_executed_units: *[0-9]*" "$log" | grep -o "[0-9]*$" || echo 0)
  rate=$(grep -o "stat::average_exec_per_sec: *[0-9]*" "$log" | grep -o "[0-9]*$" || echo 0)
  cov=$(grep -o "cov: [0-9]*" "$log" | tail -1 | grep -o "[0-9]*" || echo 0)
  corpus=$(find "$work" -type f | wc -l)
  result=ok
  if [ "$rc" -ne 0 ]; then
    status=1
    result="FOUND (rc $rc; log $log)"
    for f in "$artifacts"/*; do
      [ -f "$f" ] && cp "$f" "$src/regressions/$t/" && result+=" -> $src/regressions/$t/$(basename "$f")"
    done
  fi
  printf "%-13s %8s %10s %8s %6s %7s %s\n" "$t" "$seconds" "${execs:-0}" "${rate:-0}" "${cov:-0}" "$corpus" "$result"
done
exit $status
