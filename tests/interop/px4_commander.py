#!/usr/bin/env python3
"""A PX4 autopilot that plays the commander's mode rules, written with pymavlink (not windmpc's
code), for the hand-over and liveness tests of `windmpc fly` (runtime/cli/tests/fly_px4_rules.rs).

The rules, read from PX4's source (`src/modules/commander/`,
`ModeUtil/mode_requirements.cpp`, `HealthAndArmingChecks/checks/offboardCheck.cpp`,
`mavlink_receiver.cpp`, `mavlink_main.cpp`):
- every SET_ATTITUDE_TARGET is offboard proof of life; OFFBOARD is granted while the last one is
  younger than COM_OF_LOSS_T (1 s);
- AUTO.LOITER (Hold) needs a global position (--gps), POSCTL needs RC (--rc), AUTO.LAND is granted
  whenever armed; a refused mode is answered MAV_RESULT_TEMPORARILY_REJECTED;
- every COMMAND_ACK carries the requester as target_system / target_component;
- HEARTBEAT at 1 Hz only: a mode change shows in the next one;
- commander's ~10 Hz check: in OFFBOARD with the offboard signal older than COM_OF_LOSS_T, the
  offboard-loss failsafe fires (Position with RC, else Land) and the time is reported.

Streams LOCAL_POSITION_NED + ATTITUDE_QUATERNION at 50 Hz (the vehicle hovers still) until
--telemetry-until (the estimator lost its source), answers MPC_THR_HOVER = 0.5 and
SET_MESSAGE_INTERVAL (acked, rates kept). --loss P drops each frame to fly with probability P
(its sequence number spent, as a lost frame's is). --pilot MODE --pilot-at T: the pilot selects
MODE (POSCTL, LOITER, LAND) at T. Prints a JSON report on stdout.
"""
import argparse
import json
import math
import os
import random
import time

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

COM_OF_LOSS_T = 1.0
POSCTL = (3, 0)
OFFBOARD = (6, 0)
LOITER = (4, 3)
LAND = (4, 6)
NAMES = {POSCTL: "POSCTL", OFFBOARD: "OFFBOARD", LOITER: "AUTO.LOITER", LAND: "AUTO.LAND"}
BY_NAME = {v: k for k, v in NAMES.items()}
BY_NAME.update({"LOITER": LOITER, "LAND": LAND})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--gps", action="store_true", help="a global position is valid (Hold can be granted)")
    ap.add_argument("--rc", action="store_true", help="RC is present (Position can be granted)")
    ap.add_argument("--telemetry-until", type=float, default=math.inf)
    ap.add_argument("--loss", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--pilot", default=None)
    ap.add_argument("--pilot-at", type=float, default=math.inf)
    args = ap.parse_args()
    rng = random.Random(args.seed)

    conn = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % args.port, source_system=1, source_component=1, dialect="common"
    )
    t0 = time.monotonic()
    now = lambda: time.monotonic() - t0
    boot_ms = lambda: int(now() * 1000)

    state = {"mode": POSCTL, "last_signal": -math.inf}
    rep = {
        "failsafe_t": None,
        "set_modes": [],
        "changes": [],
        "offboard_t": None,
        "max_gap_in_offboard": 0.0,
        "setpoints_by_mask": {},
        "setpoints_after_leaving_offboard": 0,
        "frames": 0,
        "frames_dropped": 0,
        "final_mode": None,
    }
    last_setpoint = [None]
    left_offboard_t = [None]

    def set_mode(t, mode, why):
        if mode != state["mode"]:
            if state["mode"] == OFFBOARD:
                left_offboard_t[0] = t
            if mode == OFFBOARD and rep["offboard_t"] is None:
                rep["offboard_t"] = t
            state["mode"] = mode
            rep["changes"].append({"t": t, "mode": NAMES.get(mode, str(mode)), "why": why})

    def send(msg):
        """One frame to fly, or lost on the way (its sequence number spent either way)."""
        rep["frames"] += 1
        if rng.random() < args.loss:
            rep["frames_dropped"] += 1
            conn.mav.seq = (conn.mav.seq + 1) % 256
            return
        conn.mav.send(msg)

    def heartbeat():
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        main, sub = state["mode"]
        send(
            conn.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_PX4,
                base,
                (main << 16) | (sub << 24),
                mavlink2.MAV_STATE_ACTIVE,
            )
        )

    next_hb = 0.0
    next_landed = 0.0
    next_tel = 0.0
    next_check = 0.0
    pilot_done = False
    while now() < args.duration:
        t = now()
        if t >= next_hb:
            heartbeat()
            next_hb += 1.0
        if t >= next_landed:
            # PX4's land detector at 5 Hz (fly takes over only in the air).
            next_landed += 0.2
            send(conn.mav.extended_sys_state_encode(mavlink2.MAV_VTOL_STATE_UNDEFINED, mavlink2.MAV_LANDED_STATE_IN_AIR))
        if t >= next_tel:
            next_tel += 0.02
            if t < args.telemetry_until:
                send(conn.mav.local_position_ned_encode(boot_ms(), 1.0, -2.0, -2.0, 0.0, 0.0, 0.0))
                send(conn.mav.attitude_quaternion_encode(boot_ms(), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        if t >= next_check:
            next_check += 0.1
            if state["mode"] == OFFBOARD and t - state["last_signal"] > COM_OF_LOSS_T and rep["failsafe_t"] is None:
                rep["failsafe_t"] = t
                set_mode(t, POSCTL if args.rc else LAND, "offboard-loss failsafe")
        if not pilot_done and args.pilot and t >= args.pilot_at:
            pilot_done = True
            set_mode(t, BY_NAME[args.pilot], "pilot")
        m = conn.recv_match(blocking=True, timeout=0.002)
        if m is None:
            continue
        mt = m.get_type()
        if mt == "BAD_DATA" or m.get_srcSystem() != 1 or m.get_srcComponent() != 191:
            continue
        t = now()
        if mt == "SET_ATTITUDE_TARGET":
            key = str(m.type_mask)
            rep["setpoints_by_mask"][key] = rep["setpoints_by_mask"].get(key, 0) + 1
            if state["mode"] == OFFBOARD and last_setpoint[0] is not None:
                rep["max_gap_in_offboard"] = max(rep["max_gap_in_offboard"], t - last_setpoint[0])
            if left_offboard_t[0] is not None and state["mode"] != OFFBOARD:
                rep["setpoints_after_leaving_offboard"] += 1
            last_setpoint[0] = t
            state["last_signal"] = t
        elif mt == "PARAM_REQUEST_READ":
            pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            if pid == "MPC_THR_HOVER":
                send(conn.mav.param_value_encode(b"MPC_THR_HOVER", 0.5, mavlink2.MAV_PARAM_TYPE_REAL32, 1, 0))
        elif mt == "COMMAND_LONG":
            result = mavlink2.MAV_RESULT_ACCEPTED
            if m.command == mavlink2.MAV_CMD_DO_SET_MODE:
                mode = (int(m.param2), int(m.param3))
                if not int(m.param1) & 1:
                    result = mavlink2.MAV_RESULT_DENIED
                else:
                    granted = {
                        OFFBOARD: t - state["last_signal"] < COM_OF_LOSS_T,
                        LOITER: args.gps,
                        POSCTL: args.rc,
                        LAND: True,
                    }.get(mode, False)
                    rep["set_modes"].append({"t": t, "mode": NAMES.get(mode, str(mode)), "granted": granted})
                    if granted:
                        set_mode(t, mode, "DO_SET_MODE")
                    else:
                        result = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            send(conn.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
    rep["final_mode"] = NAMES.get(state["mode"], str(state["mode"]))
    rep["bad_frames"] = conn.mav.total_receive_errors
    print(json.dumps(rep))


if __name__ == "__main__":
    main()
