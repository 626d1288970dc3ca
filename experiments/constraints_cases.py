"""Cases where scale-and-clamp stalls and limits inside the hierarchy do not; figures.

Each case runs the same two-level stack (relative pose {3} in {2} first, arm
A's hand {2} in its base {1} second, fixed gains, Siciliano-Slotine
projection, dt = 0.01 s) twice:

- ``clamp``: no constraints; qdot scaled to the velocity limits, q clamped into
  the position range (the integrator's scale-and-clamp);
- ``constraints``: ``JointPositionLimits`` and ``JointVelocityLimits`` in the
  stack (plus ``ArmDistance`` in the ``through`` case); no clamp, no scaling.

Cases:

- ``panda``: two Pandas, tools horizontal (A's tool z along +x, B's tool facing it 7 cm
  away); scale-and-clamp leaves joints on their stops and both errors large.
- ``baxter``: the real Baxter, grippers facing each other with a 90 degree twist about
  the approach axis; under the clamp the right wrist w1 pins.
- ``baxter-dh``: the paper's DH Baxter with Rethink's limits, targets of a configuration
  inside the limits.
- ``through``: the DH Baxter, relative target at zero distance (the hands commanded
  through each other) for 3 s, then their start relative pose: the arm distance never
  falls below its bound and the primary task resumes.

Run:  python experiments/constraints_cases.py [CASE ...]   (writes
docs/figures/constraints_<case>.png and prints the numbers of docs/constraints.md)
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

import pinodual as pd
from pinodual.control.constraints import (
    ArmDistance,
    Constraint,
    JointPositionLimits,
    JointVelocityLimits,
    collision_model,
)
from pinodual.control.tasks.targets import TargetSample

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
DT = 0.01

_FACING = pin.utils.rotate("x", math.pi)  # tool z axes opposed


@dataclass
class Case:
    """One case: its robot, targets, duration and which constraints it adds."""

    name: str
    arm: pd.DualArm
    T12: pin.SE3
    T23: pin.SE3 | Callable[[float], TargetSample]
    duration: float
    gain: float = 2.0
    distance: bool = False

    def constraints(self) -> list[Constraint]:
        """Position and velocity limits, and the arm distance when the case asks for it."""
        out: list[Constraint] = [JointPositionLimits(self.arm), JointVelocityLimits(self.arm)]
        if self.distance:
            out.append(distance_constraint(self.arm))
        return out

    def stack(self, constrained: bool) -> pd.TaskStack:
        """The two-level stack, with :meth:`constraints` or qdot scaled to the speed limits."""
        scaled = [JointVelocityLimits(self.arm, method="scale-all")]
        return pd.TaskStack(
            [pd.RelativePoseTask(self.arm, self.T23, pd.FixedGain(self.gain)),
             pd.FramePoseTask(self.arm, self.T12, pd.FixedGain(self.gain))],
            projection="siciliano",
            constraints=self.constraints() if constrained else scaled)

    def run(self, constrained: bool, duration: float | None = None) -> pd.Result:
        """Constrained: no clamp or scaling; else scale-and-clamp."""
        return pd.simulate(self.stack(constrained), duration=duration or self.duration,
                           dt=DT, position_limits="none" if constrained else "clamp")


_FOREARMS = ("link5", "link6", "link7", "ee")


def distance_constraint(arm: pd.DualArm) -> ArmDistance:
    """Forearm, wrist and hand shapes of arm A against those of arm B, 5 cm apart."""
    geom = collision_model(arm)
    names = [o.name for o in geom.geometryObjects]
    a = [n for n in names if n.startswith("a_") and any(f"_{p}_" in n for p in _FOREARMS)]
    b = [n for n in names if n.startswith("b_") and any(f"_{p}_" in n for p in _FOREARMS)]
    return ArmDistance(arm, min_distance=0.05, influence_distance=0.2, rate=0.5,
                       pairs=[(x, y) for x in a for y in b], geometry=geom)


def _through_target(arm: pd.DualArm) -> Callable[[float], TargetSample]:
    """{3} on {2} (zero distance, start orientation) until t = 3 s, then the start pose T23(q0)."""
    start = arm.relative_placement(arm.q0)
    inside = pin.SE3(start.rotation, np.zeros(3))

    def target(t: float) -> TargetSample:
        return TargetSample(inside if t < 3.0 else start, np.zeros(6))

    return target


def case(name: str) -> Case:
    """The case ``name`` (see the module docstring)."""
    if name == "panda":
        arm = pd.DualArm.preset("panda-pair")
        T12 = pin.SE3(pin.utils.rotate("z", -0.05) @ pin.utils.rotate("y", math.pi / 2),
                      np.array([0.66, -0.46, 0.37]))
        T23 = pin.SE3(pin.utils.rotate("y", math.pi), np.array([0.0, 0.0, 0.07]))
        return Case(name, arm, T12, T23, 8.0)
    if name == "baxter":
        arm = pd.DualArm.preset("baxter")
        qa = [-0.776, 0.282, -0.5, 2.117, -0.548, 0.748, -0.682]
        q = np.array([*qa, *arm.q0[7:]])
        T23 = pin.SE3(_FACING @ pin.utils.rotate("z", math.pi / 2), np.array([0.0, 0.0, 0.18]))
        return Case(name, arm, arm.hand_a_placement(q), T23, 6.0)
    if name == "baxter-dh":
        arm = pd.DualArm.preset("baxter-dh")
        q = np.array([1.171, -0.011, 0.237, 1.046, -0.645, -0.143, -0.795,
                      -0.34, -0.389, -0.838, 0.107, 0.295, 0.883, -0.615])
        return Case(name, arm, arm.hand_a_placement(q), arm.relative_placement(q), 6.0)
    if name == "through":
        arm = pd.DualArm.preset("baxter-dh")
        start = arm.hand_a_placement(arm.q0)  # A's hand 0.2 m towards B's
        T12 = pin.SE3(start.rotation, start.translation + np.array([0.0, -0.2, 0.0]))
        return Case(name, arm, T12, _through_target(arm), 6.0,
                    gain=1.0, distance=True)
    raise KeyError(f"unknown case {name!r}; cases: {', '.join(CASES)}")


CASES = ("panda", "baxter", "baxter-dh", "through")


def summary(c: Case, res: pd.Result) -> dict[str, float]:
    """Final error norms, worst margins and how long joints sat on a limit."""
    lo, hi = c.arm.model.lowerPositionLimit, c.arm.model.upperPositionLimit
    on_stop = np.any(np.minimum(res.q - lo, hi - res.q) < 1e-9, axis=1)
    out = {"eR_final": float(np.linalg.norm(res.errors["R"][-1])),
           "ek_final": float(np.linalg.norm(res.errors["k"][-1])),
           "worst_position_margin": float(res.position_margin.min()),
           "worst_velocity_margin": float(res.velocity_margin.min()),
           "samples_on_a_stop": int(on_stop.sum()), "samples": int(res.t.size)}
    for name, m in res.constraint_margins.items():
        out[f"worst_{name}_margin"] = float(m.min())
    if c.distance and not res.constraint_margins:  # the run without constraints, measured
        d = distance_constraint(c.arm)
        out["worst_arm-distance_margin"] = min(d.margin(q, q) for q in res.q)
    return out


def figure(c: Case, plain: pd.Result, constrained: pd.Result, path: Path) -> None:
    """Errors against time, and the three joints closest to a limit, both runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    for res, style, label in ((plain, "--", "scale-and-clamp"), (constrained, "-", "constraints")):
        ax.semilogy(res.t, np.linalg.norm(res.errors["R"], axis=1) + 1e-12, style, color="C0",
                    label=f"|e_R| {label}")
        ax.semilogy(res.t, np.linalg.norm(res.errors["k"], axis=1) + 1e-12, style, color="C1",
                    label=f"|e_k| {label}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error norm [m, rad]")
    ax.set_title(f"{c.name}: task errors")
    ax.legend(fontsize=7)
    ax = axes[1]
    lo, hi = c.arm.model.lowerPositionLimit, c.arm.model.upperPositionLimit
    span = hi - lo
    closest = np.argsort(np.min(np.minimum(plain.q - lo, hi - plain.q), axis=0))[:3]
    for i, j in enumerate(closest):
        ax.plot(plain.t, (plain.q[:, j] - lo[j]) / span[j], "--", color=f"C{i + 2}")
        ax.plot(constrained.t, (constrained.q[:, j] - lo[j]) / span[j], "-", color=f"C{i + 2}",
                label=str(c.arm.model.names[int(j) + 1]))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("(q - lower) / (upper - lower)")
    ax.set_title("joints closest to a limit (dashed: clamp)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(names: list[str]) -> None:
    """Run the cases, write their figures and print their numbers."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name in names or list(CASES):
        c = case(name)
        plain, constrained = c.run(False), c.run(True)
        figure(c, plain, constrained, FIGURES / f"constraints_{name}.png")
        for label, res in (("scale-and-clamp", plain), ("constraints", constrained)):
            s = summary(c, res)
            print(f"{name:10s} {label:16s} " + " ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in s.items()))


if __name__ == "__main__":
    main(sys.argv[1:])
