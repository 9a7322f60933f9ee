#!/usr/bin/env bash
# The whole test suite on a fresh machine: set-up (idempotent), every crate's tests, then clippy.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
t0=$(date +%s)
# --no-fail-fast: report every failing crate, not only the first.
mkdir -p target
set +e  # keep going to print the summary line even when tests fail
# Manifests: every declared dependency used, test-only ones under [dev-dependencies].
scripts/check-deps.sh
deps_status=$?
cargo test --workspace --no-fail-fast 2>&1 | tee target/test-output.log
status=${PIPESTATUS[0]}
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
