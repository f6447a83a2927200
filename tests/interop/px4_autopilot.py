#!/usr/bin/env python3
"""A scripted PX4 autopilot written with pymavlink (not windmpc's code), for the interop test.

It plays PX4's side of the offboard protocol over UDP towards `windmpc fly`: HEARTBEAT (1 Hz and
on every mode change; PX4 packs the mode as main << 16 | sub << 24), COMMAND_ACK for every
COMMAND_LONG, LOCAL_POSITION_NED + ATTITUDE_QUATERNION and SCALED_PRESSURE at the rates asked
with MAV_CMD_SET_MESSAGE_INTERVAL, and PX4's rule for OFFBOARD: DO_SET_MODE with the custom-mode
flag in param1 and main mode 6 in param2 is accepted only after setpoints have streamed for more
than a second. The vehicle does not move; after offboard is entered the reported position is
moved off the reference by 0.5 m north, then east, then down, one at a time, and the setpoints
sent during each offset are kept. The vehicle faces east (yaw = pi/2), so that a north offset must
come out as a roll and an east offset as a pitch: a yaw-sign or quaternion-order bug shows as the
wrong axis. Prints a JSON report on stdout; the Rust test asserts on it.

The parser speaks MAVLink 2 from the start (MAVLINK20 set before pymavlink is imported): pymavlink
would otherwise replace its parser, and drop its signing setup, on the first MAVLink 2 frame. With
--key every frame sent is signed and every frame received must carry a valid signature (pymavlink
rejects the rest); the report counts pymavlink's good and bad signatures.
"""
import argparse
import json
import math
import os
import time

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

OFFBOARD = 6
POSCTL = 3


def packed(main, sub=0):
    return (main << 16) | (sub << 24)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--key", default=None, help="64 hex digits: sign and require signatures")
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % args.port, source_system=1, source_component=1, dialect="common"
    )
    if args.key:
        conn.setup_signing(bytes.fromhex(args.key), sign_outgoing=True, allow_unsigned_callback=None, link_id=0)

    t0 = time.monotonic()
    now = lambda: time.monotonic() - t0
    boot_ms = lambda: int(now() * 1000)

    mode = POSCTL
    armed = True
    p0 = [1.0, -2.0, -2.0]
    yaw = math.pi / 2
    intervals = {32: 0.02, 31: 0.02, 29: 0.01}  # s; PX4-like defaults until asked
    next_send = {k: 0.0 for k in intervals}
    next_hb = 0.0

    rep = {
        "bad_frames": 0,
        "from_fly": 0,
        "setpoints": 0,
        "type_masks": [],
        "thrust_min": None,
        "thrust_max": None,
        "rates_finite": True,
        "max_abs_rate": 0.0,
        "targets": [],
        "first_setpoint_t": None,
        "set_mode": [],
        "arm_commands": 0,
        "interval_requests": [],
        "offboard_t": None,
        "fly_heartbeats": 0,
        "fly_heartbeat_types": [],
        "windows": {},
        "setpoint_times": [],
        "param_requests": [],
    }
    # After offboard: (start, end, name, offset NED) relative to the offboard time.
    plan = [
        (1.0, 2.0, "baseline", [0.0, 0.0, 0.0]),
        (2.0, 2.6, "north", [0.5, 0.0, 0.0]),
        (4.0, 4.6, "east", [0.0, 0.5, 0.0]),
        (6.0, 6.6, "down", [0.0, 0.0, 0.5]),
    ]
    samples = {name: [] for (_, _, name, _) in plan}

    def heartbeat():
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        conn.mav.heartbeat_send(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, base, packed(mode), mavlink2.MAV_STATE_ACTIVE
        )
        # PX4's land detector (fly takes over only in the air).
        conn.mav.extended_sys_state_send(mavlink2.MAV_VTOL_STATE_UNDEFINED, mavlink2.MAV_LANDED_STATE_IN_AIR)

    def offset_now():
        if rep["offboard_t"] is None:
            return None, [0.0, 0.0, 0.0]
        dt = now() - rep["offboard_t"]
        for (a, b, name, off) in plan:
            if a <= dt < b:
                return name, off
        return None, [0.0, 0.0, 0.0]

    while now() < args.duration:
        t = now()
        if t >= next_hb:
            heartbeat()
            next_hb = t + 1.0
        _, off = offset_now()
        for msg_id, iv in intervals.items():
            if iv > 0 and t >= next_send[msg_id]:
                next_send[msg_id] = t + iv
                if msg_id == 32:
                    conn.mav.local_position_ned_send(
                        boot_ms(), p0[0] + off[0], p0[1] + off[1], p0[2] + off[2], 0.0, 0.0, 0.0
                    )
                elif msg_id == 31:
                    conn.mav.attitude_quaternion_send(
                        boot_ms(), math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), 0.0, 0.0, 0.0
                    )
                elif msg_id == 29:
                    conn.mav.scaled_pressure_send(boot_ms(), 1013.25, 0.0, 2000)
        m = conn.recv_match(blocking=True, timeout=0.002)
        if m is None:
            continue
        mt = m.get_type()
        if mt == "BAD_DATA":
            rep["bad_frames"] += 1
            continue
        if m.get_srcSystem() != 1 or m.get_srcComponent() != 191:
            continue
        rep["from_fly"] += 1
        if mt == "HEARTBEAT":
            rep["fly_heartbeats"] += 1
            rep["fly_heartbeat_types"].append(m.type)
        elif mt == "SET_ATTITUDE_TARGET":
            rep["setpoints"] += 1
            rep["setpoint_times"].append(t)
            if rep["first_setpoint_t"] is None:
                rep["first_setpoint_t"] = t
            if m.type_mask not in rep["type_masks"]:
                rep["type_masks"].append(m.type_mask)
            tgt = [m.target_system, m.target_component]
            if tgt not in rep["targets"]:
                rep["targets"].append(tgt)
            rates = [m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate]
            if not all(math.isfinite(r) for r in rates) or not math.isfinite(m.thrust):
                rep["rates_finite"] = False
            else:
                rep["max_abs_rate"] = max(rep["max_abs_rate"], max(abs(r) for r in rates))
                rep["thrust_min"] = m.thrust if rep["thrust_min"] is None else min(rep["thrust_min"], m.thrust)
                rep["thrust_max"] = m.thrust if rep["thrust_max"] is None else max(rep["thrust_max"], m.thrust)
            name, _ = offset_now()
            if name is not None:
                samples[name].append(rates + [m.thrust])
        elif mt == "PARAM_REQUEST_READ":
            pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            rep["param_requests"].append(pid)
            if pid == "MPC_THR_HOVER":
                conn.mav.param_value_send(b"MPC_THR_HOVER", 0.5, mavlink2.MAV_PARAM_TYPE_REAL32, 1, 0)
        elif mt == "COMMAND_LONG":
            result = mavlink2.MAV_RESULT_ACCEPTED
            if m.command == mavlink2.MAV_CMD_DO_SET_MODE:
                times = rep["setpoint_times"]
                streamed = (
                    rep["first_setpoint_t"] is not None and t - rep["first_setpoint_t"] > 1.0 and t - times[-1] < 0.5
                )
                rep["set_mode"].append({"t": t, "p1": m.param1, "p2": m.param2, "p3": m.param3, "streamed": streamed})
                if int(m.param1) & 1 and int(m.param2) == OFFBOARD and streamed:
                    if mode != OFFBOARD:
                        mode = OFFBOARD
                        rep["offboard_t"] = t
                        heartbeat()
                elif int(m.param1) & 1 and int(m.param2) in (POSCTL, 4):
                    mode = int(m.param2)
                    heartbeat()
                else:
                    result = mavlink2.MAV_RESULT_DENIED
            elif m.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                rep["arm_commands"] += 1
            elif m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
                msg_id, us = int(m.param1), m.param2
                rep["interval_requests"].append([msg_id, us])
                if msg_id in intervals and us > 0:
                    intervals[msg_id] = us * 1e-6
            conn.mav.command_ack_send(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())

    # The live parser (conn.mav), not one captured before a protocol switch.
    rep["bad_frames"] += conn.mav.total_receive_errors
    rep["wire_protocol"] = conn.WIRE_PROTOCOL_VERSION
    if args.key:
        sg = conn.mav.signing
        rep["signing"] = {
            "good": sg.goodsig_count,
            "bad": sg.badsig_count,
            "unsigned_accepted": sg.unsigned_count,
            "rejected": sg.reject_count,
        }
    for name, rows in samples.items():
        if rows:
            rep["windows"][name] = {
                "n": len(rows),
                "roll_rate": sum(r[0] for r in rows) / len(rows),
                "pitch_rate": sum(r[1] for r in rows) / len(rows),
                "yaw_rate": sum(r[2] for r in rows) / len(rows),
                "thrust": sum(r[3] for r in rows) / len(rows),
            }
    times = rep.pop("setpoint_times")
    rep["setpoint_rate_hz"] = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
    print(json.dumps(rep))


if __name__ == "__main__":
    main()
