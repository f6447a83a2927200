#!/usr/bin/env python3
"""A ground station (pymavlink, system 255) on `windmpc sitl`'s ground-station link, doing what
QGroundControl does at connection: heartbeat, the whole parameter list (PARAM_REQUEST_LIST, then
the missing indices one by one with PARAM_REQUEST_READ), then a PARAM_SET echoed back.
pymavlink's own decoding is the reference: the PX4 mode name from HEARTBEAT.custom_mode
(`mavutil.mode_string_v10`), INT32 parameters bytewise (PX4's encoding), the ATTITUDE Euler
angles against ATTITUDE_QUATERNION through pymavlink's quaternion class.

The vehicle is started by the caller (`windmpc sitl --gcs udpout:127.0.0.1:PORT ...`). Prints
`ok <step> <detail>` lines and a final JSON line; exits 1 on the first failure.

    python3 tests/interop/gcs_params.py --port 14550
"""
import argparse
import json
import struct
import sys
import time

from pymavlink import mavutil
from pymavlink.quaternion import Quaternion

DONE = {}


def ok(step, detail=""):
    DONE[step] = detail if detail != "" else True
    print(f"ok {step} {detail}", flush=True)


def recv(conn, kind, timeout=5.0, cond=lambda m: True):
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and cond(m):
            return m
    raise AssertionError(f"no {kind} within {timeout} s")


def as_int(value):
    """An INT32 parameter's value, sent bytewise in the float field (PX4)."""
    return struct.unpack("<i", struct.pack("<f", value))[0]


def run(port):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    hb = recv(conn, "HEARTBEAT", 10.0)
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4, hb
    mode = mavutil.mode_string_v10(hb)
    ok("heartbeat", f"mode {mode} (pymavlink's PX4 mode table)")
    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    # The whole list, as a ground station loads it.
    conn.mav.param_request_list_send(1, 1)
    params, count = {}, None
    end = time.time() + 10
    while time.time() < end and (count is None or len(params) < count):
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is None:
            if count is not None:
                for i in set(range(count)) - {p[0] for p in params.values()}:
                    conn.mav.param_request_read_send(1, 1, b"", i)
            continue
        count = m.param_count
        params[m.param_id] = (m.param_index, m.param_value, m.param_type)
    assert count is not None and len(params) == count, f"{len(params)} of {count}"
    assert sorted(p[0] for p in params.values()) == list(range(count)), "indices not 0..count-1"
    ok("param list", f"{count} parameters, indices 0..{count - 1}")
    int_type = mavutil.mavlink.MAV_PARAM_TYPE_INT32
    assert params["MAV_SYS_ID"][2] == int_type and as_int(params["MAV_SYS_ID"][1]) == 1, params["MAV_SYS_ID"]
    assert params["COM_OF_LOSS_T"][2] == mavutil.mavlink.MAV_PARAM_TYPE_REAL32
    ok("param types", f"MAV_SYS_ID INT32 bytewise = 1, COM_OF_LOSS_T REAL32 = {params['COM_OF_LOSS_T'][1]}")

    conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    m = recv(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "COM_OF_LOSS_T")
    assert m.param_value == 2.0, m
    conn.mav.param_set_send(1, 1, b"NAV_DLL_ACT", struct.unpack("<f", struct.pack("<i", 3))[0], int_type)
    m = recv(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "NAV_DLL_ACT")
    assert as_int(m.param_value) == 3, m
    ok("param set", "COM_OF_LOSS_T 2.0, NAV_DLL_ACT 3 echoed")
    conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    t = recv(conn, "STATUSTEXT", cond=lambda m: "unknown param" in m.text)
    ok("param unknown", t.text)

    # ATTITUDE against ATTITUDE_QUATERNION, decoded by pymavlink.
    a = recv(conn, "ATTITUDE")
    q = recv(conn, "ATTITUDE_QUATERNION")
    roll, pitch, yaw = Quaternion([q.q1, q.q2, q.q3, q.q4]).euler
    assert abs(roll - a.roll) < 0.02 and abs(pitch - a.pitch) < 0.02 and abs(yaw - a.yaw) < 0.02, (a, q)
    ok("attitude", f"euler {a.roll:.3f} {a.pitch:.3f} {a.yaw:.3f} = quaternion's")

    # A command the vehicle does not take: an answer, not silence.
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_SERVO, 0, 1, 1500, 0, 0, 0, 0, 0)
    ack = recv(conn, "COMMAND_ACK", cond=lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_SET_SERVO)
    assert ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED, ack
    ok("unsupported command", "DO_SET_SERVO -> UNSUPPORTED")
    # POSCTL while armed without an RC: PX4's TEMPORARILY_REJECTED and its STATUSTEXT.
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
    ack = recv(conn, "COMMAND_ACK", cond=lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED, ack
    ok("mode rule", "POSCTL armed without RC -> TEMPORARILY_REJECTED")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=14550)
    a = ap.parse_args()
    try:
        run(a.port)
    except Exception as e:  # noqa: BLE001
        print(json.dumps({"ok": False, "error": f"{type(e).__name__}: {e}", "done": DONE}), flush=True)
        sys.exit(1)
    print(json.dumps({"ok": True, "done": DONE}), flush=True)


if __name__ == "__main__":
    main()
