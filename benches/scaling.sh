#!/usr/bin/env bash
# The scaling table: regenerates the solver for several horizons and reports, for each, the
# generated source size, the regenerate + release-build time of mpc-generated, the solver's
# memory and the RTI step time on the acados-comparable loop (generated solver only).
#
#   bash benches/scaling.sh [OUT_DIR] [N ...]      (default: out/scaling, N = 10 20 30 50 80)
#
# Prints a Markdown table; leaves the default model's build in place when it ends.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/scaling}
shift || true
horizons=${*:-10 20 30 50 80}
mkdir -p "$out"
cargo build -q --release -p windmpc
cargo build -q --release -p mpc-codegen --features cli

echo "| N | QP variables | generated lines | build s | memory kB | step median us | p99 us | prepare us | feedback us | x RMSE m |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for n in $horizons; do
  model="$PWD/$out/s500_n$n.toml"
  sed "s/^steps = 30 /steps = $n /" models/s500.toml > "$model"
  grep -q "^steps = $n " "$model" || { echo "could not set steps = $n in $model" >&2; exit 1; }
  lines=$(./target/release/mpc-codegen --model "$model" --out "$out/generated_n$n" | sed -E 's/.*: ([0-9]+) lines.*/\1/')
  start=$(date +%s.%N)
  WINDMPC_MODEL="$model" cargo build -q --release -p mpc-generated
  end=$(date +%s.%N)
  WINDMPC_MODEL="$model" cargo build -q --release -p windmpc
  ./target/release/windmpc bench --generated-only --duration 20 --repetitions 3 --model "$model" --json "$out/bench_n$n.json" > "$out/bench_n$n.txt"
  python3 - "$out/bench_n$n.json" "$n" "$lines" "$start" "$end" <<'PY'
import json, sys
path, n, lines, start, end = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
b = json.load(open(path))
loop = b["loops"][0]
g = loop["generated"]
print(f"| {n} | {4 * n} | {lines} | {end - start:.1f} | {b['cost_floor']['solver_memory_bytes'] // 1024} | "
      f"{g['median']:.1f} | {g['p99']:.1f} | {loop['prepare_us']:.1f} | {loop['feedback_us']:.1f} | {loop['x_rmse_generated']:.5f} |")
PY
done
# Back to the default model.
cargo build -q --release -p windmpc
