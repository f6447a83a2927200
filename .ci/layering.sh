#!/usr/bin/env bash
# The layers' imports: the control layer (runtime/src/control) reads no clock, takes no lock and
# knows no MAVLink; the in-process simulator (runtime/sim/src, outside its MAVLink peers sitl/
# and px4/, which speak to `fly` over the link) imports nothing from the MAVLink layer, and no
# part of runtime/sim imports `fly`'s application (the flight loop, its config, its log): the
# simulator flies the control layer's rules (control::supervisor), not a copy of `fly`'s; in the
# MAVLink layer, link/ < px4/ < flight/.
# Comment lines are not code and are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
status=0
code() { grep -rnE "$1" "${@:2}" --include='*.rs' | grep -vE '^[^:]+:[0-9]+:\s*//' || true; }
hits=$(code 'mavlink|std::time|Instant|SystemTime|Mutex|RwLock|std::sync' runtime/src/control)
if [ -n "$hits" ]; then
    echo "runtime/src/control must read no clock, take no lock and know no MAVLink:" >&2
    echo "$hits" >&2
    status=1
fi
hits=$(code 'windmpc_runtime::mavlink' runtime/sim/src | grep -vE '^runtime/sim/src/(sitl|px4)/' || true)
if [ -n "$hits" ]; then
    echo "the simulator (runtime/sim/src outside sitl/ and px4/) must not import the MAVLink layer:" >&2
    echo "$hits" >&2
    status=1
fi
hits=$(code 'windmpc_runtime::mavlink::(flight|config|flight_log)\b' runtime/sim/src)
if [ -n "$hits" ]; then
    echo "runtime/sim must not import fly's application (mavlink::flight):" >&2
    echo "$hits" >&2
    status=1
fi
# Within the MAVLink layer the link knows nothing of PX4 or the flight, and PX4's side nothing of
# the flight (mavlink/flight uses both; neither uses it).
hits=$(code 'mavlink::(px4|flight)\b|super::(px4|flight)\b' runtime/src/mavlink/link)
hits+=$(code 'mavlink::flight\b|super::flight\b' runtime/src/mavlink/px4)
if [ -n "$hits" ]; then
    echo "runtime/src/mavlink: link/ must not import px4/ or flight/, px4/ must not import flight/:" >&2
    echo "$hits" >&2
    status=1
fi
[ "$status" = 0 ] && echo "layering: control has no clock, lock or MAVLink; the simulator imports no MAVLink layer outside its peers; link < px4 < flight"
exit "$status"
