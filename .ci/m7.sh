#!/usr/bin/env bash
# The generated solver on a Cortex-M7 (docs/m7.md), and its C ABI:
#
# 1. firmware/m7 (a workspace of its own: mpc-generated without std) built for thumbv7em-none-eabihf
#    and run under QEMU's mps2-an500 (Cortex-M7) with -icount shift=0; its output (the reference
#    cases, the acados-comparable loop: u0 and the state of every step) compared with the same
#    program built for x86 (expected identical to the bit; fails above 1e-12) and the cases with
#    `windmpc solve --case` (the std build: glibc's sin/cos and the AVX2 QP; fails above 1e-12);
# 2. the instructions per RTI step it counted, the time they mean at 480 MHz, the sections and
#    the stack's high-water mark against the STM32H743's memories;
# 3. the same for the hexa model (models/hexa.toml: N = 20, no state bounds), which fits;
# 4. the C ABI (capi/): the header checked against cbindgen's output, the C test program linked
#    against the x86 static library, its answers on the cases compared with `windmpc solve`; the
#    no_std static library for thumbv7em built and linted.
#
# Usage: .ci/m7.sh   (installs what it needs: the rustup target, qemu-system-arm, cbindgen)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=target/m7
mkdir -p "$out"

rustup target add thumbv7em-none-eabihf
if ! command -v qemu-system-arm >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q qemu-system-arm
fi
qemu() {
    # -icount shift=0: the virtual clock advances 1 ns per instruction, so the firmware's SysTick
    # (25 MHz) counts instructions (40 a tick); semihosting carries its output and exit code.
    timeout 1200 qemu-system-arm -M mps2-an500 -nographic -semihosting-config enable=on,target=native \
        -icount shift=0 -kernel "$1"
}

# --- 1. The firmware, linted on both of its targets, built, run on the M7 and on x86.
(
    cd firmware/m7
    cargo fmt --check
    cargo clippy --locked --release --target thumbv7em-none-eabihf -- -D warnings
    cargo clippy --locked --release -- -D warnings
    cargo build --locked --release --target thumbv7em-none-eabihf
    cargo build --locked --release
)
elf=firmware/m7/target/thumbv7em-none-eabihf/release/windmpc-m7
time qemu "$elf" >"$out/m7.txt"
firmware/m7/target/release/windmpc-m7 >"$out/x86.txt"
cargo build --release -p windmpc
for case in runtime/deploy/cases/*.json; do
    printf '%s ' "$(basename "$case" .json)"
    target/release/windmpc solve --case "$case"
done >"$out/solve.txt"
readelf -S -W "$elf" >"$out/sections.txt"
python3 .ci/m7_report.py "$out/m7.txt" "$out/x86.txt" "$out/solve.txt" "$out/sections.txt"

# --- 3. The hexa model's solver: no state bounds (no elastic QP), N = 20.
(
    cd firmware/m7
    WINDMPC_MODEL=models/hexa.toml CARGO_TARGET_DIR=target/hexa cargo build --locked --release --target thumbv7em-none-eabihf
    WINDMPC_MODEL=models/hexa.toml CARGO_TARGET_DIR=target/hexa cargo build --locked --release
)
hexa=firmware/m7/target/hexa/thumbv7em-none-eabihf/release/windmpc-m7
qemu "$hexa" >"$out/m7-hexa.txt"
firmware/m7/target/hexa/release/windmpc-m7 >"$out/x86-hexa.txt"
readelf -S -W "$hexa" >"$out/sections-hexa.txt"
python3 .ci/m7_report.py "$out/m7-hexa.txt" "$out/x86-hexa.txt" - "$out/sections-hexa.txt"

# --- 4. The C ABI.
.ci/capi-header.sh
cargo build --release -p windmpc-capi
libs=$(cargo rustc --release -p windmpc-capi --lib --crate-type staticlib -- --print native-static-libs 2>&1 |
    sed -n 's/.*native-static-libs: //p' | tail -1)
gcc -std=c11 -O2 -Wall -Wextra -Werror -pedantic -Icapi/include capi/tests/c/solve_case.c \
    target/release/libwindmpc_capi.a $libs -o "$out/solve_case"
"$out/solve_case" checks
for case in runtime/deploy/cases/*.json; do
    # shellcheck disable=SC2046
    c=$("$out/solve_case" $(python3 -c '
import json, sys
c = json.load(open(sys.argv[1]))
print(c.get("mode", "sqp"), *c["x0"], *c["wind"], *c.get("xref", [0] * 9))' "$case"))
    r=$(target/release/windmpc solve --case "$case")
    python3 - "$case" "$c" "$r" <<'PY'
import json, sys
case, c, r = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
for key in ("status", "iterations"):
    if c[key] != r[key]:
        sys.exit(f"{case}: {key}: C ABI {c[key]}, windmpc solve {r[key]}")
diff = max(abs(a - b) for a, b in zip(c["u0"] + [c["cost"]], r["u0"] + [r["cost"]]))
if diff > 1e-12:
    sys.exit(f"{case}: the C ABI's u0 or cost differ from windmpc solve's by {diff:.3e}")
same = c["u0"] == r["u0"] and c["cost"] == r["cost"]
print(f"{case}: C ABI u0 {c['u0']} {c['status']}: " + ("identical to windmpc solve's to the bit" if same else f"within {diff:.1e}"))
PY
done
# The flight controller's static library (no std, no allocator; the C library's abort() as panic
# handler): what a PX4 build on NuttX would link.
cargo clippy --release -p windmpc-capi --no-default-features --features panic-abort --target thumbv7em-none-eabihf -- -D warnings
cargo build --release -p windmpc-capi --no-default-features --features panic-abort --target thumbv7em-none-eabihf
ls -l target/thumbv7em-none-eabihf/release/libwindmpc_capi.a
echo "m7: all checks passed"
