"""Fails when a locked dependency needs a newer Rust than the workspace's declared rust-version
(the declaration must stay true; clippy's incompatible_msrv lint covers our own std API use)."""
import json
import subprocess
import sys


def version(text):
    parts = [int(p) for p in text.split(".")]
    return tuple(parts + [0] * (3 - len(parts)))


meta = json.loads(subprocess.check_output(["cargo", "metadata", "--format-version", "1", "--locked"]))
ours = {p["id"] for p in meta["packages"] if p["id"] in meta["workspace_members"]}
declared = {version(p["rust_version"]) for p in meta["packages"] if p["id"] in ours}
if len(declared) != 1:
    sys.exit(f"workspace members declare different rust-versions: {sorted(declared)}")
(msrv,) = declared
needs = [(version(p["rust_version"]), p["name"], p["version"]) for p in meta["packages"]
         if p["id"] not in ours and p.get("rust_version")]
worst = max(needs)
print(f"rust-version {'.'.join(map(str, msrv))}; the most demanding dependency: {worst[1]} {worst[2]} needs {'.'.join(map(str, worst[0]))}")
too_new = [n for n in needs if n[0] > msrv]
if too_new:
    sys.exit(f"dependencies need a newer Rust than the declared rust-version: {sorted(too_new, reverse=True)[:5]}")
