"""Effort-model calibration: the paper's experiment in our simulator (DESIGN §4).

A cylinder (length 10 cm, radius 3 cm, 0.01 kg) is held mid-air between the
open pads; the gripper closes with effort ε (motor force limit
``FORCE_PER_EFFORT_N · ε`` per finger) for ``close_steps``, the cylinder is let
go, and after ``hold_steps`` the normal force Σ|F_n| over the pad contacts
is measured. Sweeping ε over [0.01, 1.25] and fitting F = a·ε + b by least
squares gives the model the controller inverts.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from replay.dataset import atomic_write_bytes
from sim import robot_model as rm
from sim.effort import EFFORT_RANGE, FORCE_PER_EFFORT_N, PAPER_A, PAPER_B
from sim.scene import SceneConfig, build_scene

FloatArray = NDArray[np.float64]
CYLINDER_LENGTH_M = 0.10
CYLINDER_RADIUS_M = 0.03
CYLINDER_MASS_KG = 0.01


@dataclasses.dataclass(frozen=True)
class GripperCalibration:
    """Fitted F = a·ε + b (N) with R², and the measured points."""

    a: float
    b: float
    r2: float
    efforts: FloatArray
    forces_n: FloatArray
    solver_iterations: int

    def to_json(self) -> dict[str, object]:
        """The JSON document of ``sim/data/gripper_effort.json``."""
        return {
            "model": "F = a * effort + b",
            "a": self.a,
            "b": self.b,
            "r2": self.r2,
            "paper": {"a": PAPER_A, "b": PAPER_B},
            "force_per_effort_n": FORCE_PER_EFFORT_N,
            "solver_iterations": self.solver_iterations,
            "experiment": {
                "cylinder_length_m": CYLINDER_LENGTH_M,
                "cylinder_radius_m": CYLINDER_RADIUS_M,
                "cylinder_mass_kg": CYLINDER_MASS_KG,
            },
            "efforts": [float(v) for v in self.efforts],
            "forces_n": [float(v) for v in self.forces_n],
        }


def measure_force(effort: float, solver_iterations: int = 150, close_steps: int = 100,
                  hold_steps: int = 100) -> float:  # fmt: skip
    """Normal force (N) on the cylinder held mid-air with ``effort``."""
    scene = build_scene(SceneConfig(solver_iterations=solver_iterations))
    try:
        client = scene.client
        tcp, quat = scene.tcp_pose()
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=CYLINDER_RADIUS_M, height=CYLINDER_LENGTH_M,
            physicsClientId=client,
        )  # fmt: skip
        body = p.createMultiBody(CYLINDER_MASS_KG, col, -1, tcp.tolist(), physicsClientId=client)
        p.changeDynamics(body, -1, lateralFriction=1.0, spinningFriction=0.02,
                         physicsClientId=client)  # fmt: skip
        scene.container = body
        hold = p.createConstraint(body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                  tcp.tolist(), physicsClientId=client)  # fmt: skip
        force = FORCE_PER_EFFORT_N * effort
        for _ in range(close_steps):
            scene.command_gripper(0.0, force)
            scene.step()
        p.removeConstraint(hold, physicsClientId=client)
        samples = []
        for k in range(hold_steps):
            scene.command_gripper(0.0, force)
            scene.step()
            if k >= hold_steps - 20:
                samples.append(scene.normal_force(body))
        return float(np.mean(samples))
    finally:
        scene.close()


def fit_line(x: FloatArray, y: FloatArray) -> tuple[float, float, float]:
    """Least-squares y = a·x + b; returns (a, b, R²)."""
    a, b = np.polyfit(x, y, 1)
    pred = a * x + b
    ss_res = float(np.sum((y - pred) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return float(a), float(b), 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def calibrate(n_efforts: int = 25, solver_iterations: int = 150, progress: bool = False
              ) -> GripperCalibration:  # fmt: skip
    """Run the sweep of ``n_efforts`` efforts evenly over EFFORT_RANGE and fit the line."""
    efforts = np.linspace(EFFORT_RANGE[0], EFFORT_RANGE[1], n_efforts)
    it = efforts
    if progress:
        from tqdm import tqdm

        it = tqdm(efforts, desc="calibrate-gripper", unit="effort")
    forces = np.array([measure_force(float(e), solver_iterations) for e in it])
    a, b, r2 = fit_line(efforts, forces)
    return GripperCalibration(a, b, r2, efforts, forces, solver_iterations)


def write_calibration(cal: GripperCalibration, path: Path) -> Path:
    """Write the JSON (atomically) and a PNG plot beside it; returns the PNG path."""
    atomic_write_bytes(path, (json.dumps(cal.to_json(), indent=1) + "\n").encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    ax.plot(cal.efforts, cal.forces_n, "o", ms=3, label="measured (ours)")
    xs = np.array(EFFORT_RANGE)
    ax.plot(xs, cal.a * xs + cal.b, "-", label=f"ours: F = {cal.a:.2f} ε + {cal.b:.3f} "
            f"(R² = {cal.r2:.4f})")  # fmt: skip
    ax.plot(xs, PAPER_A * xs + PAPER_B, "--", label=f"paper: F = {PAPER_A} ε + {PAPER_B}")
    ax.set_xlabel("effort ε")
    ax.set_ylabel("normal force F (N)")
    ax.set_title(f"gripper effort model ({rm.GRIPPER_STROKE_M * 1000:.0f} mm stroke)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    png = path.with_suffix(".png")
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(png, buf.getvalue())
    return png
