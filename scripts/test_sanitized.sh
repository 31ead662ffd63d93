#!/usr/bin/env bash
# The whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer,
# built into build-asan/ (a second build directory; incremental like
# setup.sh). Any finding fails its test: UBSan halts on the first error, ASan
# always does, and LeakSanitizer checks every test process at exit.
# Usage: bash scripts/test_sanitized.sh [ctest arguments, e.g. -R Fusion]
# SANITIZE_TARGETS="io_test geometry_test ..." builds and runs only those test
# executables (the tests of targets not built are skipped); SANITIZE_EXCLUDE
# is a regex of tests to leave out.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=build-asan CMAKE_ARGS="-DDIFFUSTEREO_SANITIZE=ON" \
  BUILD_TARGETS="${SANITIZE_TARGETS:-}" bash scripts/setup.sh
exclude=${SANITIZE_EXCLUDE:-}
[ -n "${SANITIZE_TARGETS:-}" ] && exclude="_NOT_BUILT${exclude:+|$exclude}"
skip=()
[ -n "$exclude" ] && skip=(-E "$exclude")
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
# Without address-space randomisation: older ASan runtimes fail to map their
# shadow memory under the high mmap entropy of recent kernels.
run=()
setarch "$(uname -m)" -R true 2>/dev/null && run=(setarch "$(uname -m)" -R)
"${run[@]}" ctest --test-dir build-asan --output-on-failure -j2 --timeout 1200 \
  "${skip[@]}" "$@"
