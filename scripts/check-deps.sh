#!/usr/bin/env bash
# Every dependency a crate declares is used by it: each name under [dependencies],
# [dev-dependencies] or [build-dependencies] of crates/*/Cargo.toml must appear in that crate's
# sources as `name_with_underscores::` or `use name_with_underscores` (src/, tests/, benches/,
# examples/, build.rs), and a normal dependency that only its tests use (tests/, benches/,
# examples/, `#[cfg(test)]` modules) belongs in [dev-dependencies]. No network and no cargo plugin needed. Exits non-zero naming
# the crate and the dependency.
#
# One kind of use names no path: torch-sys is declared so that the crate's build.rs receives
# libtorch's lib directory (`DEP_TCH_LIBTORCH_LIB`, passed only to direct dependents of the
# `links = "tch"` crate); it counts as used when build.rs reads that variable.
set -euo pipefail
cd "$(dirname "$0")/.."

# The names of one manifest section: lines `name = ...` or `name.workspace = true`.
deps_of() { # manifest section
    awk -v want="[$2]" '
        /^\[/ { on = ($0 == want); next }
        on && /^[A-Za-z0-9_-]+( *=|\.)/ { sub(/[ .=].*/, ""); print }
    ' "$1"
}

# Whether any Rust file under the given paths names crate `$1` (underscored).
uses() { # name paths...
    local name=$1
    shift
    local paths=()
    for p in "$@"; do [ -e "$p" ] && paths+=("$p"); done
    [ ${#paths[@]} -eq 0 ] && return 1
    grep -rqE --include='*.rs' "(^|[^A-Za-z0-9_])${name}::|use +${name}( |;|::|$)|extern crate +${name}" "${paths[@]}"
}

# Whether the non-test code of a crate names `$1`: src/ and build.rs with each file cut at its
# first `#[cfg(test)]` line (the test module closes every file here).
uses_outside_tests() { # name dir
    local f
    for f in $(find "$2/src" -name '*.rs' 2>/dev/null) "$2/build.rs"; do
        [ -f "$f" ] || continue
        if awk '/^#\[cfg\(test\)\]/ { exit } { print }' "$f" |
            grep -E "(^|[^A-Za-z0-9_])$1::|use +$1( |;|::|$)|extern crate +$1" >/dev/null; then
            return 0
        fi
    done
    return 1
}

status=0
for manifest in crates/*/Cargo.toml; do
    dir=$(dirname "$manifest")
    crate=$(awk -F'"' '/^name *=/ { print $2; exit }' "$manifest")
    for section in dependencies dev-dependencies build-dependencies; do
        for dep in $(deps_of "$manifest" "$section"); do
            if [ "$dep" = torch-sys ] && grep -q DEP_TCH_ "$dir/build.rs" 2>/dev/null; then
                continue
            fi
            name=${dep//-/_}
            if ! uses "$name" "$dir/src" "$dir/tests" "$dir/benches" "$dir/examples" "$dir/build.rs"; then
                echo "check-deps: $crate declares $dep under [$section] but never uses it ($dir)" >&2
                status=1
            elif [ "$section" = dependencies ] && ! uses_outside_tests "$name" "$dir"; then
                echo "check-deps: $crate uses $dep only in its tests: move it to [dev-dependencies] ($dir)" >&2
                status=1
            fi
        done
    done
done
[ "$status" -eq 0 ] && echo "check-deps: every declared dependency is used"
exit "$status"
