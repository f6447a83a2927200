#!/usr/bin/env bash
# The C ABI's header (capi/include/windmpc.h) is cbindgen's output for capi/src/lib.rs: a doc
# comment or a type changed there without the header regenerated fails here. Run early in CI
# (a drift fails in two minutes, not after the whole suite) and by .ci/m7.sh. Installs cbindgen
# 0.29.4 under target/tools on its first run. cbindgen's --verify rewrites the header when it
# differs, so after a failure `git diff capi/include` shows the drift (restore it or commit it).
#
# Usage: .ci/capi-header.sh            check
#        .ci/capi-header.sh --bless    regenerate the header
set -euo pipefail
cd "$(dirname "$0")/.."
cbindgen=target/tools/bin/cbindgen
if ! [ -x "$cbindgen" ]; then
    cargo install cbindgen --version 0.29.4 --locked --root target/tools
fi
if [ "${1:-}" = "--bless" ]; then
    exec "$cbindgen" --config capi/cbindgen.toml --crate windmpc-capi --output capi/include/windmpc.h
fi
"$cbindgen" --config capi/cbindgen.toml --crate windmpc-capi --verify --output capi/include/windmpc.h ||
    { echo "capi/include/windmpc.h differs from cbindgen's output: regenerate it with .ci/capi-header.sh --bless" >&2; exit 1; }
echo "capi/include/windmpc.h: cbindgen's output"
