#!/usr/bin/env bash
# Usage (on the Pi, as root, from a checkout holding the aarch64 build):
#   sudo runtime/deploy/install.sh [BINARY]   (default target/aarch64-unknown-linux-gnu/release/windmpc,
#                                             else target/release/windmpc for a build on the Pi)
#
# Installs windmpc as a service: the binary in /usr/local/bin, the model file the solver was
# generated from as /etc/windmpc/model.toml, the example config and link address (kept if they
# exist: they are the user's), the checklist, the unit; creates the `windmpc` user (groups
# dialout, i2c). Does not enable or start the service: do that after the checklist.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-target/aarch64-unknown-linux-gnu/release/windmpc}
[ -x "$bin" ] || bin=target/release/windmpc
model=${WINDMPC_MODEL:-models/s500.toml}
install -m 0755 "$bin" /usr/local/bin/windmpc
id windmpc >/dev/null 2>&1 || useradd --system --no-create-home --shell /usr/sbin/nologin windmpc
for group in dialout i2c; do
    getent group "$group" >/dev/null || groupadd --system "$group"
done
install -d -m 0755 /etc/windmpc
# The model must be the one the binary was generated from (fly checks its hash).
install -m 0644 "$model" /etc/windmpc/model.toml
[ -e /etc/windmpc/windmpc.toml ] || install -m 0644 runtime/deploy/windmpc.toml /etc/windmpc/windmpc.toml
[ -e /etc/windmpc/windmpc.env ] || install -m 0644 runtime/deploy/windmpc.env /etc/windmpc/windmpc.env
install -m 0644 runtime/deploy/CHECKLIST.md /etc/windmpc/CHECKLIST.md
install -m 0644 runtime/deploy/windmpc.service /etc/systemd/system/windmpc.service
systemctl daemon-reload
/usr/local/bin/windmpc solve --case runtime/deploy/cases/hover-headwind.json
echo "installed; read /etc/windmpc/CHECKLIST.md, then: systemctl enable --now windmpc; journalctl -u windmpc -f"
