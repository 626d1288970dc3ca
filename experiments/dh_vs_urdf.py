"""Table 1 against the real Baxter: how far the paper's DH arm is from the URDF's left arm.

Samples joint configurations of the real left arm uniformly within its joint
limits (seeded), maps each to Table 1's joint coordinates (``theta = q +
offset``, the mapping of :func:`pinodual.models.dh.baxter_table`: joint 2 is
shifted by pi/2) and compares the DH end effector, DH frame 7 in DH frame 0,
with a frame of the real arm in ``left_arm_mount`` ({1} of the ``baxter``
preset):

- **raw**: DH frame 0 = ``left_arm_mount`` and DH frame 7 = the real frame;
- **fitted**: ``T_1F(q) ~ X T_07(theta) Y`` with one constant base transform
  ``X`` (DH frame 0 in {1}) and one constant tool transform ``Y`` (the real
  frame in DH frame 7), fitted by Gauss-Newton on the SE(3) residuals
  ``log6(T_1F^-1 X T_07 Y)`` (metres and radians weighted alike).

As a check of where the fitted residual comes from, the fit is repeated with
Table 1's d3 and d5 replaced by the URDF's joint offsets (``URDF_D``).

Errors: position in m (reported in mm), rotation angle in rad (reported in deg).

Run:  python experiments/dh_vs_urdf.py [--samples 1000] [--seed 0]
      [--out experiments/dh_vs_urdf.json]
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.exceptions import ConfigError
from pinodual.models.dh import DHTable, baxter_table
from pinodual.models.dual_arm import DualArm
from pinodual.study.results import versions

HERE = Path(__file__).parent
TIPS = ("left_wrist", "left_hand_link", "left_gripper_base_link", "left_gripper")
"""Real frames compared with DH frame 7: the w2 link, the hand, the gripper base, the
preset's end effector {2} (``left_gripper``)."""
TABLE1_MINUS_URDF = (0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0)
"""theta (Table 1) - q (URDF) per joint [rad], as in :func:`baxter_table`'s limits."""

URDF_D = {2: 0.102 + 0.26242, 4: 0.10359 + 0.2707}
"""d3 and d5 [m] from the URDF's joint origins (e0 + e1, w0 + w1 along the link),
by 0-based joint index; Table 1 prints 0.364 and 0.374."""


def urdf_d_table() -> DHTable:
    """Table 1 with d3 and d5 set to the URDF's :data:`URDF_D` (everything else as printed)."""
    table = baxter_table()
    joints = tuple(replace(j, d=URDF_D[i]) if i in URDF_D else j
                   for i, j in enumerate(table.joints))
    return DHTable(joints, name="baxter-urdf-d")


def sample_configurations(arm: DualArm, n: int, seed: int) -> NDArray[np.float64]:
    """``n`` configurations of arm A (the left arm), uniform within its joint limits [rad].

    Returns:
        Shape (n, 7), columns in the order of ``arm.a_joints``.

    Raises:
        ConfigError: ``n`` is not an integer >= 1.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"samples must be an integer >= 1, got {n!r}")
    idx = arm.a_idx
    lo = arm.model.lowerPositionLimit[idx]
    up = arm.model.upperPositionLimit[idx]
    rng = np.random.default_rng(seed)
    return np.asarray(lo + (up - lo) * rng.random((n, idx.size)), dtype=float)


def real_poses(arm: DualArm, qs: NDArray[np.float64], frame: str) -> list[pin.SE3]:
    """Pose of the real ``frame`` in ``left_arm_mount`` ({1}) at each row of ``qs``."""
    model, data = arm.model, arm.model.createData()
    base = model.getFrameId(arm.frames[1])
    tip = model.getFrameId(frame)
    out = []
    for qa in qs:
        q = np.array(arm.q0, dtype=float)
        q[arm.a_idx] = qa
        pin.framesForwardKinematics(model, data, q)
        out.append(data.oMf[base].actInv(data.oMf[tip]))
    return out


def dh_poses(table: DHTable, qs: NDArray[np.float64]) -> list[pin.SE3]:
    """Table 1's end effector (DH frame 7 in DH frame 0) at each URDF configuration row."""
    offset = np.asarray(TABLE1_MINUS_URDF)
    out = []
    for qa in qs:
        m = table.end_effector(qa + offset)
        out.append(pin.SE3(m[:3, :3], m[:3, 3]))
    return out


def errors(real: Sequence[pin.SE3], model: Sequence[pin.SE3], base: pin.SE3,
           tool: pin.SE3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position [m] and rotation [rad] errors of ``base * model_i * tool`` against ``real_i``."""
    pos = np.empty(len(real))
    rot = np.empty(len(real))
    for i, (r, m) in enumerate(zip(real, model, strict=True)):
        d = r.actInv(base * m * tool)
        pos[i] = float(np.linalg.norm(d.translation))
        rot[i] = float(np.linalg.norm(pin.log3(d.rotation)))
    return pos, rot


def fit_base_tool(real: Sequence[pin.SE3], model: Sequence[pin.SE3], iterations: int = 50,
                  tol: float = 1e-12) -> tuple[pin.SE3, pin.SE3, int]:
    """Least-squares constant ``X`` (base) and ``Y`` (tool) with ``real_i ~ X model_i Y``.

    Gauss-Newton over SE(3) x SE(3) on ``r_i = log6(real_i^-1 X model_i Y)``,
    with the updates ``X <- X exp(dx)``, ``Y <- Y exp(dy)`` and the exact
    Jacobians ``dr/ddy = Jlog6(E_i)``, ``dr/ddx = Jlog6(E_i) Ad((model_i Y)^-1)``.
    Started from ``X = I`` and ``Y`` exact on the first sample.

    Returns:
        ``(X, Y, iterations used)``.
    """
    base = pin.SE3.Identity()
    tool = model[0].actInv(real[0])
    used = 0
    while used < iterations:
        used += 1
        rows_j, rows_r = [], []
        for r, m in zip(real, model, strict=True):
            e = r.actInv(base * m * tool)
            jl = pin.Jlog6(e)
            rows_r.append(pin.log6(e).vector)
            rows_j.append(np.hstack([jl @ (m * tool).inverse().action, jl]))
        jac, res = np.vstack(rows_j), np.concatenate(rows_r)
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        base = base * pin.exp6(step[:6])
        tool = tool * pin.exp6(step[6:])
        if float(np.linalg.norm(step)) < tol:
            break
    return base, tool, used


def _stats(values: NDArray[np.float64], scale: float) -> dict[str, float]:
    v = values * scale
    return {"mean": float(v.mean()), "median": float(np.median(v)),
            "rms": float(np.sqrt(np.mean(v * v))), "max": float(v.max())}


def _pose(t: pin.SE3) -> dict[str, list[float]]:
    return {"translation_m": [round(float(x), 6) for x in t.translation],
            "rpy_rad": [round(float(x), 6) for x in pin.rpy.matrixToRpy(t.rotation)]}


def compare(samples: int = 1000, seed: int = 0, tips: Sequence[str] = TIPS) -> dict[str, Any]:
    """The whole comparison: raw and fitted errors for each real frame of ``tips``.

    Returns:
        ``{"samples", "seed", "tips": {frame: {"raw", "fitted", "fitted_urdf_d"}}}``;
        positions in mm, rotations in deg (``mean``, ``median``, ``rms``, ``max``),
        the fitted ``base`` (DH frame 0 in {1}) and ``tool`` (the frame in DH frame 7).
    """
    arm = DualArm.preset("baxter")
    table = baxter_table()
    qs = sample_configurations(arm, samples, seed)
    model = dh_poses(table, qs)
    check = dh_poses(urdf_d_table(), qs)
    out: dict[str, Any] = {"samples": samples, "seed": seed, "table1_d7_m": table.joints[-1].d,
                           "tips": {}}
    for frame in tips:
        real = real_poses(arm, qs, frame)
        pos, rot = errors(real, model, pin.SE3.Identity(), pin.SE3.Identity())
        base, tool, used = fit_base_tool(real, model)
        fpos, frot = errors(real, model, base, tool)
        out["tips"][frame] = {
            "raw": {"position_mm": _stats(pos, 1e3), "rotation_deg": _stats(rot, 180 / math.pi)},
            "fitted": {"position_mm": _stats(fpos, 1e3),
                       "rotation_deg": _stats(frot, 180 / math.pi),
                       "base": _pose(base), "tool": _pose(tool), "iterations": used},
        }
        cbase, ctool, cused = fit_base_tool(real, check)
        cpos, crot = errors(real, check, cbase, ctool)
        out["tips"][frame]["fitted_urdf_d"] = {
            "position_mm": _stats(cpos, 1e3), "rotation_deg": _stats(crot, 180 / math.pi),
            "base": _pose(cbase), "tool": _pose(ctool), "iterations": cused}
    return out


def main() -> None:
    """Run the comparison and write the report."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE / "dh_vs_urdf.json")
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    report = {"versions": versions(), **compare(args.samples, args.seed)}
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    for frame, r in report["tips"].items():
        print(f"{frame:24s} raw {r['raw']['position_mm']['median']:8.1f} mm "
              f"(max {r['raw']['position_mm']['max']:7.1f})  fitted "
              f"{r['fitted']['position_mm']['median']:6.2f} mm "
              f"(max {r['fitted']['position_mm']['max']:6.2f}, rot max "
              f"{r['fitted']['rotation_deg']['max']:.3f} deg)  tool "
              f"{r['fitted']['tool']['translation_m']}  URDF d3, d5: max "
              f"{r['fitted_urdf_d']['position_mm']['max']:.2g} mm")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
