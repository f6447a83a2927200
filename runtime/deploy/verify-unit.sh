#!/usr/bin/env bash
# Usage: runtime/deploy/verify-unit.sh WINDMPC_BINARY
#
# `systemd-analyze verify` on runtime/deploy/windmpc.service with its ExecStart pointed at the
# given binary (verify insists that it exists). Fails on any complaint but the two keys that
# systemd < 254 does not know yet (RestartSteps, RestartMaxDelaySec: the restart back-off).
set -euo pipefail
unit_dir=$(mktemp -d)
trap 'rm -rf "$unit_dir"' EXIT
sed "s|/usr/local/bin/windmpc|$(realpath "$1")|" "$(dirname "$0")/windmpc.service" > "$unit_dir/windmpc.service"
out=$(systemd-analyze verify "$unit_dir/windmpc.service" 2>&1) || { echo "$out" >&2; exit 1; }
rest=$(echo "$out" | grep -v -e "Unknown key 'RestartSteps'" -e "Unknown key 'RestartMaxDelaySec'" | grep -v '^$' || true)
if [ -n "$rest" ]; then
    echo "$rest" >&2
    exit 1
fi
echo "windmpc.service: verified ($(systemd-analyze --version | head -1))"
