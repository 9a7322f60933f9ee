#!/usr/bin/env bash
# The whole test suite on a fresh machine: set-up (idempotent), every crate's tests, then clippy.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The set-up ran: a test whose input it installs (WordNet, GloVe) fails when that is absent
# instead of skipping (ksgn_plumbing::setup_missing).
export KSGN_REQUIRE_SETUP=1
t0=$(date +%s)
# --no-fail-fast: report every failing crate, not only the first.
mkdir -p target
set +e  # keep going to print the summary line even when tests fail
# Manifests: every declared dependency used, test-only ones under [dev-dependencies].
scripts/check-deps.sh
deps_status=$?
cargo test --workspace --no-fail-fast 2>&1 | tee target/test-output.log
status=${PIPESTATUS[0]}
# The tests that read ../shared/data (the 3DSSG / 3RScan / ScanNet originals, present for
# developers and CI, not in a user's clone) are #[ignore]d with a reason; run them here when the
# folder exists, so they cannot pass without their data. Their names start with shared_data_.
if [ -d ../shared/data ]; then
    echo "[test] ../shared/data present: cargo test --workspace -- --ignored shared_data_"
    cargo test --workspace --no-fail-fast -- --ignored shared_data_ 2>&1 | tee target/test-shared-data.log
    shared_status=${PIPESTATUS[0]}
    [ "$shared_status" -ne 0 ] && [ "$status" -eq 0 ] && status=$shared_status
    ran=$(grep -Eo '[0-9]+ passed' target/test-shared-data.log | awk '{s+=$1} END {print s+0}')
    if [ "$ran" -lt 5 ]; then
        echo "[test] only ${ran} shared-data tests ran (expected 5)"
        [ "$status" -eq 0 ] && status=1
    fi
else
    echo "[test] ../shared/data absent: the shared_data_ tests (#[ignore]d) did not run"
fi
# Lints: warnings are errors (the allowances are in the root Cargo.toml).
echo "[test] cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings 2>&1 | tail -n 30
clippy_status=${PIPESTATUS[0]}
[ "$clippy_status" -ne 0 ] && [ "$status" -eq 0 ] && status=$clippy_status
[ "$deps_status" -ne 0 ] && [ "$status" -eq 0 ] && status=$deps_status
set -e
passed=$(grep -Eo '[0-9]+ passed' target/test-output.log | awk '{s+=$1} END {print s+0}')
failed=$(grep -Eo '[0-9]+ failed' target/test-output.log | awk '{s+=$1} END {print s+0}')
echo "ksgn test summary: ${passed} passed, ${failed} failed, $(( $(date +%s) - t0 )) s (exit ${status})"
exit "$status"
