#!/usr/bin/env bash
# Runs every fuzz target of fuzz/ for a bounded time, on the stable toolchain, without cargo-fuzz.
#
#   bash scripts/fuzz.sh [seconds-per-target] [target ...]
#
# Seconds per target: the first argument, else $TVSET_FUZZ_SECONDS, else 45. Targets: the
# remaining arguments, else every fuzz/fuzz_targets/*.rs. Each target starts from its committed
# seed corpus fuzz/corpus/<target>/ (new inputs go to a scratch copy, so the committed corpus
# stays as it is) and runs under libFuzzer with -max_total_time, a per-input -timeout and an
# -rss_limit_mb. A crash, a panic, a timeout or an out-of-memory input is saved under
# fuzz/artifacts/<target>/ and makes the script exit non-zero.
#
# The build uses the coverage instrumentation that cargo-fuzz uses (SanitizerCoverage with
# inline 8-bit counters, PC table and compare tracing, --cfg fuzzing), minus the address
# sanitizer (nightly-only; the fuzzed code has no unsafe), with debug assertions and overflow
# checks on. With cargo-fuzz and nightly, `cd fuzz && cargo fuzz run <target>` works as well.
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_TARGET=${1:-${TVSET_FUZZ_SECONDS:-45}}
shift || true
TIMEOUT=${TVSET_FUZZ_TIMEOUT:-10}
RSS_MB=${TVSET_FUZZ_RSS_MB:-2048}

HOST=$(rustc -vV | sed -n 's/^host: //p')
FLAGS=(
  --cfg fuzzing
  -Cpasses=sancov-module
  -Cllvm-args=-sanitizer-coverage-level=4
  -Cllvm-args=-sanitizer-coverage-inline-8bit-counters
  -Cllvm-args=-sanitizer-coverage-pc-table
  -Cllvm-args=-sanitizer-coverage-trace-compares
  -Cdebug-assertions
  -Coverflow-checks
)
case "$HOST" in *linux*) FLAGS+=(-Cllvm-args=-sanitizer-coverage-stack-depth) ;; esac

if [ "$#" -gt 0 ]; then
  TARGETS=("$@")
else
  TARGETS=()
  for f in fuzz/fuzz_targets/*.rs; do TARGETS+=("$(basename "$f" .rs)"); done
fi

echo "== fuzz: build (${TARGETS[*]})"
# --target keeps RUSTFLAGS off build scripts and proc macros, as cargo-fuzz does. Not --locked:
# fuzz/Cargo.lock is a starting point that cargo brings up to date when the core's dependencies
# change (the fuzz crate is its own workspace, so nothing else would).
BIN_ARGS=()
for t in "${TARGETS[@]}"; do BIN_ARGS+=(--bin "$t"); done
RUSTFLAGS="${FLAGS[*]}" cargo build --manifest-path fuzz/Cargo.toml --release \
  --target "$HOST" --target-dir fuzz/target "${BIN_ARGS[@]}"

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
failed=()
for t in "${TARGETS[@]}"; do
  bin="fuzz/target/$HOST/release/$t"
  mkdir -p "fuzz/artifacts/$t" "$WORK/$t"
  seeds="fuzz/corpus/$t"
  [ -d "$seeds" ] || mkdir -p "$seeds"
  echo "== fuzz: $t for ${SECONDS_PER_TARGET}s (seeds: $(find "$seeds" -type f | wc -l))"
  set +e
  "$bin" "$WORK/$t" "$seeds" \
    -max_total_time="$SECONDS_PER_TARGET" -timeout="$TIMEOUT" -rss_limit_mb="$RSS_MB" \
    -max_len=8192 -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" \
    >"$WORK/$t.log" 2>&1
  rc=$?
  set -e
  grep -E '^(stat::number_of_executed_units|stat::average_exec_per_sec|stat::peak_rss_mb)|^#[0-9]+ +DONE|ERROR|panicked|deadly signal|Test unit written' "$WORK/$t.log" || true
  if [ "$rc" -ne 0 ]; then
    echo "!! fuzz: $t failed (exit $rc):" >&2
    grep -E -m1 -A14 'panicked at|ERROR: libFuzzer' "$WORK/$t.log" | grep -v '^ *at /rustc' >&2 || tail -n 40 "$WORK/$t.log" >&2
    grep -E 'Test unit written|^Base64' "$WORK/$t.log" >&2 || true
    failed+=("$t")
  fi
done

if [ "${#failed[@]}" -gt 0 ]; then
  echo "fuzz: FAILED: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
  exit 1
fi
echo "fuzz: ${#TARGETS[@]} targets, ${SECONDS_PER_TARGET}s each, no crash"
