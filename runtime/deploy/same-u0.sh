#!/usr/bin/env bash
# Usage: runtime/deploy/same-u0.sh HOST_WINDMPC AARCH64_WINDMPC
#
# Solves every case in runtime/deploy/cases/ with the host (x86) binary and with the aarch64
# binary under qemu-user, and fails unless u0, the status, the iterations and the cost agree.
# They are expected to agree to the bit (both builds do the same IEEE operations in the same
# order, and glibc's sin/cos/tan are the same code on both): the check fails on any difference
# above 1e-12 and reports a smaller one by name, so a change that breaks bit-identity is seen.
set -euo pipefail
host=$1
pi=$2
cases="$(dirname "$0")/cases"
for case in "$cases"/*.json; do
    a=$("$host" solve --case "$case")
    b=$(qemu-aarch64 -L /usr/aarch64-linux-gnu "$pi" solve --case "$case")
    python3 - "$case" "$a" "$b" <<'PY'
import json, sys
case, a, b = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
for key in ("status", "iterations"):
    if a[key] != b[key]:
        sys.exit(f"{case}: {key} x86 {a[key]} vs aarch64 {b[key]}")
diff = max(abs(x - y) for x, y in zip(a["u0"] + [a["cost"]], b["u0"] + [b["cost"]]))
if diff > 1e-12:
    sys.exit(f"{case}: u0 or cost differ by {diff:.3e} (x86 {a['u0']}, aarch64 {b['u0']})")
same = a["u0"] == b["u0"] and a["cost"] == b["cost"]
print(f"{case}: u0 {a['u0']} {a['status']} after {a['iterations']}: "
      + ("identical to the bit on x86 and aarch64" if same else f"within {diff:.1e} (not to the bit)"))
PY
done
