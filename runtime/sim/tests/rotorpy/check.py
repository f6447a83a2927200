"""RotorPy's side of runtime/sim/tests/rotorpy_check.rs: reads the cases the Rust test wrote
(our plant's coefficients and a grid of airspeeds, rotor speeds, body rates), evaluates RotorPy's
own Multirotor (rotorpy.vehicles.multirotor, `pip install rotorpy`) on each, writes its answers.

Frames: our plant is body FRD, RotorPy body FLU; S = diag(1, -1, -1) maps one to the other
(a rotation by pi about x, so cross products map too). Usage: check.py IN.json OUT.json
"""
import json
import sys

import numpy as np
from rotorpy.vehicles.multirotor import Multirotor

S = np.diag([1.0, -1.0, -1.0])


def vehicle(p):
    rotors = {f"r{i + 1}": S @ np.array(r) for i, r in enumerate(p["hubs"])}
    params = {
        "mass": p["mass"], "Ixx": p["inertia"][0], "Iyy": p["inertia"][1], "Izz": p["inertia"][2],
        "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
        "num_rotors": 4, "rotor_pos": rotors,
        # Our spin s_i adds s_i k_m T_i about FRD z (down); RotorPy adds dir_i k_m w^2 about FLU z (up).
        "rotor_directions": -np.array(p["spin"]),
        "c_Dx": p["body"][0], "c_Dy": p["body"][1], "c_Dz": p["body"][2],
        "k_eta": p["k_f"], "k_m": p["k_m"], "k_d": p["k_d"], "k_z": p["k_z"], "k_h": p["k_h"],
        "k_flap": p["k_flap_rotorpy"],
        "tau_m": p["tau_m"], "rotor_speed_min": 0.0, "rotor_speed_max": 5000.0,
    }
    return Multirotor(params, aero=True, control_abstraction="cmd_motor_speeds",
                      integrator_kwargs={"method": "RK45", "rtol": 1e-11, "atol": 1e-9})


def main():
    cases = json.load(open(sys.argv[1]))
    out = {"wrench": [], "motors": []}
    for p in cases["vehicles"]:
        mr = vehicle(p)
        for c in p["wrench_cases"]:
            f, m = mr.compute_body_wrench(S @ np.array(c["rates"]), np.array(c["speeds"]), S @ np.array(c["airspeed"]))
            out["wrench"].append({"force": list(S @ f), "moment": list(S @ m)})
        for c in p["motor_cases"]:
            state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3),
                     "wind": np.zeros(3), "rotor_speeds": np.array(c["speeds"], dtype=float)}
            mr.tau_m = c["tau"]
            s = mr.step(state, {"cmd_motor_speeds": np.array(c["target"], dtype=float)}, c["t"])
            out["motors"].append({"speeds": list(s["rotor_speeds"])})
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
