"""Side by side with RotorPy: simulated vehicle-seconds per CPU-second, N = 1, 10, 100.

``python -m benchmarks.rotorpy_compare`` (needs ``pip install rotorpy``, the ``bench`` extra).
Both fly every vehicle from hover to a setpoint 1 m away under their own controller, stepped at
sitl-fleet's physics rate (400 Hz): ours is :class:`sitl_sim.sim.QuadrotorFleet` (the paper's
model, eq. 32-35, RK4, and the backstepping loops, all vehicles in one compiled call); RotorPy's is one
``rotorpy.vehicles.multirotor.Multirotor`` per vehicle (Crazyflie parameters, rotor dynamics
and aerodynamic drag, scipy's adaptive RK45 per step) under its ``SE3Control``. The models
differ (RotorPy's is richer), so the ratio is the price of each, not a like-for-like race.
RotorPy's batched, torch-based ``BatchedMultirotor`` is left out: it needs torch, which
``rotorpy`` does not install.
"""
from __future__ import annotations

import argparse
import importlib.util
import time
from importlib import metadata
from collections.abc import Sequence

import numpy as np

from benchmarks.common import Table, run_cli
from sitl_sim.control import Reference
from sitl_sim.defaults import DEFAULT_PHYSICS_HZ
from sitl_sim.sim import QuadrotorFleet, hover_state

COUNTS = (1, 10, 100)


def ours_vehicle_s_per_cpu_s(count: int, sim_s: float) -> float:
    fleet = QuadrotorFleet(hover_state(np.tile([0.0, 0.0, 10.0], (count, 1))), physics_hz=DEFAULT_PHYSICS_HZ)
    fleet.reference = Reference(pos_m=np.tile([1.0, 0.5, 10.5], (count, 1)))
    fleet.step(1)  # compiled kernels loaded
    start = time.process_time()
    fleet.step(round(sim_s * DEFAULT_PHYSICS_HZ))
    return count * sim_s / (time.process_time() - start)


def rotorpy_vehicle_s_per_cpu_s(count: int, sim_s: float) -> float:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    vehicles = [Multirotor(quad_params) for _ in range(count)]
    controllers = [SE3Control(quad_params) for _ in range(count)]
    states = [v.initial_state for v in vehicles]
    goal = {"x": np.array([1.0, 0.5, 0.5]), "x_dot": np.zeros(3), "x_ddot": np.zeros(3), "x_dddot": np.zeros(3),
            "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0, "yaw_ddot": 0.0}
    dt = 1.0 / DEFAULT_PHYSICS_HZ
    start = time.process_time()
    for k in range(round(sim_s * DEFAULT_PHYSICS_HZ)):
        for i, (vehicle, controller) in enumerate(zip(vehicles, controllers)):
            states[i] = vehicle.step(states[i], controller.update(k * dt, states[i], goal), dt)
    return count * sim_s / (time.process_time() - start)


def measure(sim_s: float = 1.0) -> Table:
    table = Table(f"Against RotorPy: simulated vehicle-seconds per CPU-second ({DEFAULT_PHYSICS_HZ:g} Hz steps)",
                  ["N", "ours", "RotorPy", "ours / RotorPy"])
    if importlib.util.find_spec("rotorpy") is None:
        table.notes.append("RotorPy is not installed (pip install rotorpy): no comparison")
        return table
    for count in COUNTS:
        rotorpy_s = sim_s if count < 100 else sim_s / 4  # RotorPy needs ~1 ms of CPU per vehicle-step
        ours = ours_vehicle_s_per_cpu_s(count, max(sim_s, 10.0))
        theirs = rotorpy_vehicle_s_per_cpu_s(count, rotorpy_s)
        table.rows.append([str(count), f"{ours:,.0f}", f"{theirs:,.2f}", f"{ours / theirs:,.0f}×"])
    table.notes.append(f"RotorPy {metadata.version('rotorpy')}: {sim_s:g} s of sim time ({sim_s / 4:g} s at "
                       f"N = 100); ours: {max(sim_s, 10.0):g} s")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--sim-seconds", type=float, default=1.0, help="RotorPy's sim time per N (default 1)")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.sim_seconds)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
