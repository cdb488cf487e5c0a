#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan, tests/fuzz/) into build-fuzz/ and runs each
# for a bounded time; exits non-zero on any crash, sanitizer report, leak, timeout or
# out-of-memory. See tests/fuzz/README.md.
#   scripts/fuzz.sh            20 s per target
#   scripts/fuzz.sh 300        300 s per target
#   FUZZ_TARGETS="fuzz_scene" scripts/fuzz.sh 60     only these targets
#   BUILD_DIR=... JOBS=2       build directory (default build-fuzz) and build parallelism (default 2)
#   FUZZ_SEED=0                random seed (default 1: the same mutations every run, so CI does
#                              not turn red at random; a longer or seed-0 run explores further)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-20}"
build="${BUILD_DIR:-$here/build-fuzz}"
jobs="${JOBS:-2}"
targets=(${FUZZ_TARGETS:-fuzz_scene fuzz_fluid_service fuzz_dem_service fuzz_client_reply fuzz_checkpoint fuzz_command_line fuzz_stl})

# scripts/setup.sh installs the project's libraries (CI runs it first, through scripts/test.sh);
# the fuzz build also needs clang, its sanitizer and libFuzzer runtimes and its OpenMP.
missing=()
for p in clang libclang-rt-14-dev libomp-dev cmake; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "fuzz: installing missing Debian packages: ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -qq || true
  $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

start=$(date +%s)
san="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fsanitize=fuzzer-no-link"
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang CXX=clang++ cmake -S "$here" -B "$build" -DLBMDEM_FUZZ=ON -DLBMDEM_NATIVE=OFF \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only" \
    -DCMAKE_C_FLAGS="$san" -DCMAKE_CXX_FLAGS="$san" >/dev/null
fi
cmake --build "$build" -j"$jobs" --target "${targets[@]}"
built=$(date +%s)
echo "fuzz: build took $((built - start)) s"

# ASan: no leak reports from the OpenMP and ZeroMQ runtimes' threads at exit; UBSan: stack traces.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"

status=0
for t in "${targets[@]}"; do
  name="${t#fuzz_}"
  work="$build/fuzz-corpus/$name"   # new inputs go here, not into the committed seeds
  mkdir -p "$work" "$build/fuzz-artifacts"
  seeds=()
  for d in "$here/tests/fuzz/corpus/$name" $([ "$t" = fuzz_scene ] && echo "$here/scenes $here/tests/bad_scenes"); do
    [ -d "$d" ] && seeds+=("$d")
  done
  dict=()
  [ -f "$here/tests/fuzz/$name.dict" ] && dict=("-dict=$here/tests/fuzz/$name.dict")
  echo "fuzz: $t for $seconds s"
  if ! "$build/tests/fuzz/$t" "$work" "${seeds[@]}" "${dict[@]}" -max_total_time="$seconds" -seed="${FUZZ_SEED:-1}" \
      -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -print_final_stats=1 \
      -artifact_prefix="$build/fuzz-artifacts/$name-" >"$build/fuzz-$name.log" 2>&1; then
    status=1
    echo "fuzz: $t FAILED; log $build/fuzz-$name.log, inputs $build/fuzz-artifacts/$name-*"
    tail -n 60 "$build/fuzz-$name.log"
  else
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|cov:" "$build/fuzz-$name.log" | tail -n 3 || true
  fi
done
echo "fuzz: all done in $(( $(date +%s) - start )) s (build $((built - start)) s)"
exit "$status"
