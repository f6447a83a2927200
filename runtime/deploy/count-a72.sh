#!/usr/bin/env bash
# Usage: runtime/deploy/count-a72.sh [SHORT_S LONG_S]   (default 0.5 1.5: 15 and 45 steps)
#
# Instructions per RTI step of the generated solver for the Pi 4's instruction set (aarch64),
# counted, not timed, and the Cortex-A72 step time they mean. Where the CPU's counters can be
# read (on the Pi itself) `windmpc bench --counts` counts each step; a virtual machine has no
# such counters, so this script counts under qemu-user instead: `-singlestep` makes every guest
# instruction its own translation block and `-d nochain,exec` traces every block executed, so
# the trace has one line per instruction retired in user space (the kernel's work is not in it,
# as it is not in the user-space perf count). It runs the acados-comparable loop of
# `bench --counts` for SHORT_S and for LONG_S seconds; the difference of the two totals over
# the difference of the steps is the mean instruction count of one loop step there (startup
# and the first, cold steps cancel; the loop's own plant step is a few hundred instructions of
# it). Needs the aarch64 lean binary (.cargo/config.toml; the guide's docs/src/raspberry-pi.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
short=${1:-0.5}
long=${2:-1.5}
bin=${WINDMPC_AARCH64:-target/aarch64-unknown-linux-gnu/release/windmpc}
count() {
    qemu-aarch64 -L /usr/aarch64-linux-gnu -singlestep -d nochain,exec -D /dev/stdout \
        "$bin" bench --counts --duration "$1" | grep -c '^Trace'
}
ops=$(qemu-aarch64 -L /usr/aarch64-linux-gnu "$bin" bench --counts --duration "$short" | sed -n 's/^floating-point operations per step[^:]*: \([0-9]*\) .*/\1/p')
a=$(count "$short")
b=$(count "$long")
python3 - "$short" "$long" "$a" "$b" "$ops" <<'PY'
import sys
short, long, a, b, ops = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
ts = 1 / 30  # the S500's sample time: the script counts the default model's solver
steps = round(long / ts) - round(short / ts)
per_step = (b - a) / steps
print(f"aarch64 instructions per RTI step (qemu-user, mean of steps {round(short / ts)}..{round(long / ts)} "
      f"of the acados-comparable loop): {per_step:.0f}; {ops} floating-point operations, "
      f"{per_step / ops:.2f} instructions per operation")
# The same assumptions as windmpc_baselines::bench::counts (A72_IPC, PI4_CLOCKS_GHZ).
for ghz in (1.5, 1.8):
    t = [per_step / (ipc * ghz * 1e3) for ipc in (0.7, 1.0, 1.5)]
    print(f"Cortex-A72 at {ghz} GHz, IPC 0.7 / 1.0 / 1.5: {t[0]:.0f} / {t[1]:.0f} / {t[2]:.0f} us per step "
          f"(the paper's Python + acados: ~10 ms on the Pi 4, {10e3 / t[1]:.0f}x at IPC 1.0)")
# A step costs more than its floating-point operations (loads, stores, loop control) and far
# less than 20 instructions each; outside that the count is broken, not the solver.
if not ops <= per_step <= 20 * ops:
    sys.exit(f"implausible count: {per_step:.0f} instructions for {ops} operations")
PY
