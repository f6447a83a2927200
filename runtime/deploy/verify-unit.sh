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
# Every file fly writes by windmpc.toml (the in-control marker, the signing timestamp, set or
# commented out) lies in a folder the unit lets it write under ProtectSystem=strict
# (StateDirectory, LogsDirectory, ReadWritePaths): checked without systemd.
here="$(dirname "$0")"
writable=()
for d in $(sed -n 's/^StateDirectory=//p' "$here/windmpc.service"); do writable+=("/var/lib/$d"); done
for d in $(sed -n 's/^LogsDirectory=//p' "$here/windmpc.service"); do writable+=("/var/log/$d"); done
for d in $(sed -n 's/^ReadWritePaths=//p' "$here/windmpc.service"); do writable+=("${d#-}"); done
bad=0
while read -r key path; do
    ok=0
    for w in "${writable[@]}"; do
        case "$path" in "$w"/*) ok=1 ;; esac
    done
    if [ "$ok" = 0 ]; then
        echo "windmpc.toml: $key = $path is not writable under the unit's ProtectSystem=strict (writable: ${writable[*]})" >&2
        bad=1
    fi
done < <(sed -n -E 's/^[# ]*(in_control_marker|timestamp_file) = "([^"]+)".*/\1 \2/p' "$here/windmpc.toml")
[ "$bad" = 0 ] || exit 1
echo "windmpc.toml: every file fly writes is in a writable folder (${writable[*]})"
