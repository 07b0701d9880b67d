#!/usr/bin/env bash
# Builds and runs every cargo-fuzz target of fuzz/ for N seconds each (default 20); exits
# non-zero when a target crashes (panic, violated invariant, timeout, OOM).
#
#   scripts/fuzz.sh [seconds] [target...]
#
# Runs on the stable toolchain: `--sanitizer none` (cbefore-core forbids unsafe code, so
# AddressSanitizer adds little; `-Zsanitizer` needs nightly). FUZZ_SANITIZER=address uses ASan
# through RUSTC_BOOTSTRAP=1 (the stable toolchain ships the ASan runtime). CBEFORE_FUZZ_STRICT=1
# also enforces the checks of open findings (docs/reliability.md). Crash inputs land in
# fuzz/artifacts/<target>/; copy them into fuzz/regressions/<target>/ (they are then replayed by
# `cargo test -p cbefore-core --test fuzz_regressions`, or for tlog_decode by
# `cargo test -p cbefore-mavlink --test fuzz_regressions`). The working corpus grows in
# fuzz/corpus-work/ (git-ignored), seeded from fuzz/corpus/.
set -euo pipefail
secs="${1:-20}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(stream_push profile_json restore_state tlog_decode)
fi
cd "$(dirname "$0")/../fuzz"
command -v cargo-fuzz >/dev/null || { echo "cargo-fuzz missing: cargo install cargo-fuzz" >&2; exit 2; }
san="${FUZZ_SANITIZER:-none}"
if [ "$san" != "none" ]; then
    export RUSTC_BOOTSTRAP=1
fi
start=$(date +%s)
if ! cargo fuzz build --sanitizer "$san" >artifacts-build.log 2>&1; then tail -n 20 artifacts-build.log >&2; echo "build failed" >&2; exit 2; fi
echo "build: $(( $(date +%s) - start )) s"
status=0
for t in "${targets[@]}"; do
    mkdir -p "corpus-work/$t" "artifacts/$t"
    log="artifacts/$t/last-run.log"
    set +e
    cargo fuzz run --sanitizer "$san" "$t" "corpus-work/$t" "corpus/$t" -- \
        -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 >"$log" 2>&1
    rc=$?
    set -e
    execs=$(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}' | tail -n 1)
    rate=$(grep -E '^stat::average_exec_per_sec' "$log" | awk '{print $2}' | tail -n 1)
    if [ $rc -ne 0 ]; then
        status=1
        echo "$t: CRASH (exit $rc) after ${execs:-?} executions; see fuzz/$log"
        grep -E "panicked at|ERROR: libFuzzer|Test unit written" -A1 "$log" | head -n 8 || true
    else
        echo "$t: ok, ${execs:-?} executions in ${secs} s (${rate:-?}/s), corpus $(ls "corpus-work/$t" | wc -l) units"
    fi
done
exit $status
