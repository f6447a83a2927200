#!/usr/bin/env python3
"""MAVSDK-Python (the PX4 project's client library, its C++ core `mavsdk_server` bundled in the
wheel) flies `windmpc sitl` in the order of MAVSDK's own examples (takeoff_and_land.py,
offboard_attitude.py, offboard_attitude_rate.py (the body-rate example), offboard_velocity_ned.py,
params.py):

  discovery -> health wait (is_global_position_ok, is_home_position_ok, is_local_position_ok)
  -> telemetry: position, attitude_euler, in_air, flight_mode, battery
  -> param: get MPC_THR_HOVER, set/get COM_OF_LOSS_T (float) and COM_OBL_RC_ACT (int), all params
  -> action: arm, takeoff (MIS_TAKEOFF_ALT), hold
  -> offboard: one setpoint, start (as the examples), attitude rates, attitude, NED velocity, stop
  -> action: land, wait until on the ground, disarm
  -> a command the sitl does not model (reboot) gets an answer (UNSUPPORTED), not silence.

The vehicle is started by the caller (`windmpc sitl --landed --mavlink udpout:127.0.0.1:PORT`).
Prints one `ok <step> <detail>` line per step and a final JSON line; exits 1 on the first failure.

    python3 tests/interop/mavsdk_sitl.py --port 14540 --grpc-port 50051
"""
import argparse
import asyncio
import json
import math
import os
import sys
import time

from mavsdk import System
from mavsdk.action import ActionError
from mavsdk.offboard import Attitude, AttitudeRate, OffboardError, VelocityNedYaw
from mavsdk.telemetry import FlightMode

RESULTS = {}


def ok(step, detail=""):
    RESULTS[step] = detail if detail != "" else True
    print(f"ok {step} {detail}", flush=True)


async def first(aiter, pred=lambda _: True, timeout=20.0, what="value"):
    """The first item of the async stream that satisfies pred, within timeout s."""

    async def go():
        async for x in aiter:
            if pred(x):
                return x

    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"no {what} within {timeout} s")


async def run(port, grpc_port):
    drone = System(port=grpc_port)
    await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
    await first(drone.core.connection_state(), lambda s: s.is_connected, what="connection")
    ok("discovery")

    health = await first(
        drone.telemetry.health(),
        lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_local_position_ok,
        what="health with global, home and local position ok",
    )
    ok("health", f"armable={health.is_armable}")

    home = await first(drone.telemetry.home(), what="home")
    assert abs(home.latitude_deg - 47.397742) < 1e-5 and abs(home.longitude_deg - 8.545594) < 1e-5, home
    pos = await first(drone.telemetry.position(), what="position")
    assert abs(pos.latitude_deg - home.latitude_deg) < 1e-4, pos
    assert abs(pos.relative_altitude_m) < 0.3, pos
    ok("telemetry.position", f"{pos.latitude_deg:.6f},{pos.longitude_deg:.6f} rel {pos.relative_altitude_m:.2f} m")
    att = await first(drone.telemetry.attitude_euler(), what="attitude_euler")
    assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5, att
    ok("telemetry.attitude_euler", f"roll {att.roll_deg:.2f} pitch {att.pitch_deg:.2f} yaw {att.yaw_deg:.2f}")
    in_air = await first(drone.telemetry.in_air(), what="in_air")
    assert in_air is False, "a landed vehicle reports in_air"
    ok("telemetry.in_air", in_air)
    mode = await first(drone.telemetry.flight_mode(), what="flight_mode")
    ok("telemetry.flight_mode", str(mode))
    bat = await first(drone.telemetry.battery(), what="battery")
    assert 0 < bat.remaining_percent <= 100 and bat.voltage_v > 12, bat
    ok("telemetry.battery", f"{bat.voltage_v:.2f} V {bat.remaining_percent:.0f} %")

    hover = await drone.param.get_param_float("MPC_THR_HOVER")
    assert 0.05 < hover < 0.95, hover
    ok("param.get_param_float", f"MPC_THR_HOVER {hover:.4f}")
    await drone.param.set_param_float("COM_OF_LOSS_T", 1.5)
    assert abs(await drone.param.get_param_float("COM_OF_LOSS_T") - 1.5) < 1e-6
    await drone.param.set_param_int("COM_OBL_RC_ACT", 5)
    assert await drone.param.get_param_int("COM_OBL_RC_ACT") == 5
    ok("param.set_param", "COM_OF_LOSS_T 1.5, COM_OBL_RC_ACT 5")
    allp = await drone.param.get_all_params()
    names = [p.name for p in allp.float_params] + [p.name for p in allp.int_params]
    assert "COM_OF_LOSS_T" in names and "COM_OBL_RC_ACT" in names, names
    ok("param.get_all_params", len(names))

    await drone.action.set_takeoff_altitude(2.5)
    await drone.action.arm()
    await first(drone.telemetry.armed(), lambda a: a, what="armed")
    ok("action.arm")
    await drone.action.takeoff()
    await first(drone.telemetry.in_air(), lambda a: a, what="in_air after takeoff")
    p = await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.2, timeout=30, what="takeoff altitude")
    ok("action.takeoff", f"rel {p.relative_altitude_m:.2f} m")
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, what="HOLD after takeoff")
    await drone.action.hold()
    ok("action.hold")

    # offboard_attitude_rate.py: one setpoint, then start, then fly the rates.
    await drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, hover))
    try:
        await drone.offboard.start()
    except OffboardError as e:
        raise AssertionError(f"offboard.start after the first setpoint: {e._result.result}")
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD, what="OFFBOARD")
    ok("offboard.start")
    await drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 30.0, hover))
    await asyncio.sleep(1.5)
    av = await first(drone.telemetry.attitude_angular_velocity_body(), what="angular velocity")
    assert av.yaw_rad_s > math.radians(15), av
    ok("offboard.set_attitude_rate", f"yaw rate {math.degrees(av.yaw_rad_s):.1f} deg/s for 30 asked")
    # offboard_attitude.py, at yaw 90 deg: a yaw-sign or quaternion-order bug (in the sitl's
    # decoding of MAVSDK's quaternion or in its ATTITUDE_QUATERNION) shows here.
    await drone.offboard.set_attitude(Attitude(0.0, 0.0, 90.0, hover))
    await asyncio.sleep(2.0)
    att = await first(drone.telemetry.attitude_euler(), what="attitude")
    assert 80.0 < att.yaw_deg < 100.0 and abs(att.roll_deg) < 4, att
    q = await first(drone.telemetry.attitude_quaternion(), what="attitude_quaternion")
    assert abs(q.w - 0.7071) < 0.1 and abs(q.z - 0.7071) < 0.1 and abs(q.x) < 0.05 and abs(q.y) < 0.05, q
    ok("offboard.set_attitude.yaw", f"yaw {att.yaw_deg:.1f} deg for 90 asked, q w {q.w:.3f} z {q.z:.3f}")
    await drone.offboard.set_attitude(Attitude(10.0, 0.0, 90.0, hover))
    await asyncio.sleep(1.0)
    att = await first(drone.telemetry.attitude_euler(), what="attitude")
    assert 6.0 < att.roll_deg < 14.0 and 80.0 < att.yaw_deg < 100.0, att
    ok("offboard.set_attitude", f"roll {att.roll_deg:.1f} deg at yaw {att.yaw_deg:.1f} for 10 at 90 asked")
    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    await asyncio.sleep(3.0)
    # offboard_velocity_ned.py: 1 m/s north.
    await drone.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
    await asyncio.sleep(3.0)
    pv = await first(drone.telemetry.position_velocity_ned(), what="position_velocity_ned")
    assert 0.7 < pv.velocity.north_m_s < 1.3 and abs(pv.velocity.east_m_s) < 0.3, pv
    ok("offboard.set_velocity_ned", f"north {pv.velocity.north_m_s:.2f} m/s for 1 asked")
    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    await asyncio.sleep(2.0)
    await drone.offboard.stop()
    await first(drone.telemetry.flight_mode(), lambda m: m != FlightMode.OFFBOARD, what="out of OFFBOARD")
    ok("offboard.stop")

    await drone.action.land()
    await first(drone.telemetry.in_air(), lambda a: not a, timeout=40, what="on the ground after land")
    ok("action.land")
    await drone.action.disarm()
    await first(drone.telemetry.armed(), lambda a: not a, what="disarmed")
    ok("action.disarm")

    # Not modelled: the sitl answers as PX4 does for a command it does not take, never silence.
    try:
        await drone.action.reboot()
        raise AssertionError("reboot accepted by a vehicle that does not model it")
    except ActionError as e:
        assert "UNSUPPORTED" in str(e._result.result) or "DENIED" in str(e._result.result), e
        ok("action.reboot", str(e._result.result))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=14540)
    ap.add_argument("--grpc-port", type=int, default=50051)
    a = ap.parse_args()
    start = time.time()
    try:
        asyncio.run(asyncio.wait_for(run(a.port, a.grpc_port), 100))
    except Exception as e:  # noqa: BLE001 (every failure is reported, with the steps done)
        print(json.dumps({"ok": False, "error": f"{type(e).__name__}: {e}", "done": RESULTS}), flush=True)
        # mavsdk_server's gRPC threads would keep the interpreter alive: exit at once.
        os._exit(1)
    print(json.dumps({"ok": True, "seconds": round(time.time() - start, 1), "done": RESULTS}), flush=True)
    # mavsdk_server runs in a child process; exit without waiting for its gRPC streams.
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
