"""AdaptiveGain: its equations re-implemented, the adaptation law's properties, the
stack's joint speed limiting, and the seed study against the tuned fixed gains."""

import math

import numpy as np
import pytest

from pinodual import AdaptiveGain, ConfigError, DualArm, FrameTask, GainError, TaskStack
from pinodual.control.tasks.frame import frame_pose
from pinodual.study.experiments import (
    ADAPTIVE_DEFAULTS,
    load_experiment,
    make_arm,
    run_experiment,
)
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import result_metrics
from tests.reference import priority_velocity


class AdaptiveReference:
    """The module docstring's equations, component by component in plain Python."""

    def __init__(self, blocks, k0, gain_max, rate, tolerance, integral_time, integral_max):
        self.blocks = list(blocks)
        self.k = [float(v) for v in k0]
        self.z = [0.0] * sum(blocks)
        self.p = (gain_max, rate, tolerance, integral_time, integral_max)
        self.saved = None

    def step(self, e, dt):
        gain_max, rate, tol, ti, imax = self.p
        self.saved = (list(self.k), list(self.z))
        u = []
        start = 0
        for b, size in enumerate(self.blocks):
            idx = range(start, start + size)
            start += size
            norm = math.sqrt(sum(e[i] ** 2 for i in idx))
            d = max(norm - tol, 0.0)
            self.k[b] = min(gain_max, 0.75 / dt, self.k[b] + rate * d * d * dt)
            k = self.k[b]
            for i in idx:
                ui = k * e[i]
                if ti > 0:
                    z = self.z[i] + e[i] * dt
                    if k > 0:
                        zmax = imax * ti / k
                        z = min(max(z, -zmax), zmax)
                    self.z[i] = z
                    ui += k * z / ti
                u.append(ui)
        return u

    def scaled(self):
        self.k, self.z = list(self.saved[0]), list(self.saved[1])


PARAMS = dict(gain_max=40.0, rate=300.0, tolerance=0.01, integral_time=0.5, integral_max=0.3)


def test_matches_independent_reimplementation():
    rng = np.random.default_rng(3)
    k0 = [0.5, 12.0]
    g = AdaptiveGain(5, (3, 2), gains=k0, **PARAMS)
    ref = AdaptiveReference((3, 2), k0, **PARAMS)
    dt = 0.01
    saw_clamp = saw_dead_zone = False
    for step in range(300):
        scale = 0.2 if step % 7 == 3 else 1.0
        e = rng.normal(scale=0.3 if step < 150 else 0.004, size=5)
        u = g(e, dt)
        expected = ref.step(e.tolist(), dt)
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)
        if scale < 1.0:
            g.command_scaled(scale)
            ref.scaled()
        np.testing.assert_allclose(g.gains, ref.k, rtol=1e-12, atol=0)
        np.testing.assert_allclose(g.integral, ref.z, rtol=1e-12, atol=1e-15)
        kc = np.repeat(g.gains, (3, 2))
        saw_clamp |= bool(np.any(np.isclose(np.abs(kc * g.integral / 0.5), 0.3)))
        saw_dead_zone |= bool(np.linalg.norm(e[3:]) < 0.01)
    assert saw_clamp and saw_dead_zone  # both branches of the equations were exercised
    # command_into: same numbers, in the caller's buffers, out = feed-forward + u
    g.reset()
    ref = AdaptiveReference((3, 2), k0, **PARAMS)
    out, u = np.zeros(5), np.zeros(5)
    xd = rng.normal(size=5)
    for _ in range(20):
        e = rng.normal(scale=0.1, size=5)
        g.command_into(e, dt, xd, out, u)
        expected = np.array(ref.step(e.tolist(), dt))
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out, xd + expected, rtol=1e-12, atol=1e-12)


def test_gains_bounded_monotone_and_frozen_in_tolerance_band():
    rng = np.random.default_rng(0)
    g = AdaptiveGain(3, gains=[0.0], gain_max=25.0, rate=1e4, tolerance=0.02,
                     integral_time=0.0)
    last = 0.0
    for _ in range(200):
        g(rng.normal(scale=0.5, size=3), 0.01)
        k = float(g.gains[0])
        assert last <= k <= 25.0
        last = k
    assert last == 25.0  # large errors drive the gain to its bound, never past it
    h = AdaptiveGain(3, gains=[2.0], rate=1e6, tolerance=0.02)
    for _ in range(100):
        e = rng.normal(size=3)
        h(0.019 * e / np.linalg.norm(e), 0.01)  # inside the band: no growth
    assert h.gains[0] == 2.0
    # with integral_time = 0 the command is exactly k e
    e = np.array([0.1, -0.2, 0.05])
    np.testing.assert_allclose(g(e, 0.01), 25.0 * e, rtol=1e-15)


def test_integral_anti_windup():
    # A constant error forever: the integral command stays within integral_max,
    # and while the stack reports scaled commands the integral does not move.
    g = AdaptiveGain(2, gains=[5.0], rate=0.0, integral_time=0.2, integral_max=0.1)
    e = np.array([0.3, -0.1])
    for _ in range(500):
        u = g(e, 0.01)
        assert np.all(np.abs(u - 5.0 * e) <= 0.1 + 1e-15)
    np.testing.assert_allclose(np.abs(5.0 * g.integral / 0.2), [0.1, 0.1], rtol=1e-12)
    g.reset()
    z_before = g.integral.copy()
    for _ in range(50):
        g(e, 0.01)
        g.command_scaled(0.5)
    np.testing.assert_array_equal(g.integral, z_before)
    np.testing.assert_array_equal(g.gains, [5.0])


def test_zero_gain_and_zero_integral_bound():
    # k = 0 with integral_max = 0: the command is 0 and stays finite (no 0/0 bound)
    g = AdaptiveGain(2, gains=[0.0], rate=0.0, integral_max=0.0)
    ref = AdaptiveReference((2,), [0.0], 60.0, 0.0, 1e-4, 0.3, 0.0)
    for e in ([0.1, -0.2], [0.3, 0.0], [-0.5, 0.1]):
        u = g(np.array(e), 0.01)
        np.testing.assert_array_equal(u, [0.0, 0.0])
        np.testing.assert_allclose(u, ref.step(e, 0.01), atol=0)
        np.testing.assert_allclose(g.integral, ref.z, rtol=1e-15)
    h = AdaptiveGain(2, gains=[3.0], rate=0.0, integral_max=0.0)
    np.testing.assert_allclose(h(np.array([0.1, -0.2]), 0.01), [0.3, -0.6], rtol=1e-15)
    np.testing.assert_array_equal(h.integral, [0.0, 0.0])


def test_random_initialisation_is_seeded():
    a = AdaptiveGain(6, (3, 3), seed=4)
    b = AdaptiveGain(6, (3, 3), seed=4)
    np.testing.assert_array_equal(a.gains, b.gains)
    np.testing.assert_array_equal(
        a.gains, np.random.default_rng(4).uniform(0.0, a.gain_max, size=2))
    assert not np.array_equal(a.gains, AdaptiveGain(6, (3, 3), seed=5).gains)


@pytest.mark.parametrize("kwargs", [
    {"blocks": (3, 2)}, {"gain_max": 0.0}, {"gain_max": math.inf}, {"rate": -1.0},
    {"tolerance": -0.1}, {"integral_time": -1.0}, {"integral_max": math.nan},
    {"gains": [1.0]}, {"gains": [1.0, 100.0]}, {"seed": -1}, {"limits_joint_speed": 1},
])
def test_bad_arguments(kwargs):
    args = {"blocks": (3, 3), **kwargs}
    with pytest.raises(GainError):
        AdaptiveGain(6, **args)


def test_bad_step():
    g = AdaptiveGain(3, gain_max=60.0)
    with pytest.raises(GainError, match="shape"):
        g(np.zeros(4), 0.01)
    with pytest.raises(GainError, match="dt"):
        g(np.zeros(3), 0.0)
    g(np.full(3, 1.0), 0.02)  # the step bounds the gain: k dt <= 0.75
    assert g.gains[0] == 0.75 / 0.02


def _stack(arm, projection, seed, limit=True):
    rng = np.random.default_rng(seed)
    tasks = []
    for frame, ref, name in ((3, 2, "R"), (2, 1, "k")):
        q = arm.q0 + rng.uniform(-0.8, 0.8, arm.nq)
        f, r = arm.frames[frame], arm.frames[ref]
        target = frame_pose(arm.state(q, [f, r]), f, r)
        gain = AdaptiveGain(6, (3, 3), gains=[60.0, 60.0], limits_joint_speed=limit)
        tasks.append(FrameTask(arm, f, target, gain, reference=r, name=name))
    return TaskStack([[tasks[0]], [tasks[1]]], projection=projection)


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_stack_keeps_joint_speeds_and_priority(projection):
    arm = DualArm.preset("baxter-dh")
    vmax = arm.model.velocityLimit
    rng = np.random.default_rng(11)
    limited = 0
    for seed in range(20):
        stack = _stack(arm, projection, seed)
        free = _stack(arm, projection, seed, limit=False)
        q = np.clip(arm.q0 + rng.uniform(-0.5, 0.5, arm.nq), arm.model.lowerPositionLimit,
                    arm.model.upperPositionLimit)
        qdot = stack.velocity(q, 0.0, 0.01)
        unlimited = free.velocity(q, 0.0, 0.01)
        assert np.all(np.abs(qdot) <= vmax)
        J1 = stack.tasks[0].jacobian(stack.state, 0.0)
        J2 = stack.tasks[1].jacobian(stack.state, 0.0)
        u1, u2 = stack.commands
        # constant targets: no feed-forward; the primary gets exactly its (scaled) command
        np.testing.assert_allclose(J1 @ qdot, u1, atol=1e-9)
        if np.any(np.abs(unlimited) > vmax):
            limited += 1
            s1 = np.linalg.norm(u1) / np.linalg.norm(free.commands[0])
            assert s1 <= 1.0 + 1e-12
            np.testing.assert_allclose(u1, s1 * free.commands[0], rtol=1e-9, atol=1e-12)
            # the gains took back this step's updates: still the initial ones
            np.testing.assert_array_equal(stack.tasks[0].gain.gains, [60.0, 60.0])
        else:  # inside the limits: the stack's usual solution, the reference one
            np.testing.assert_allclose(qdot, unlimited, rtol=0, atol=0)
            np.testing.assert_allclose(qdot, priority_velocity([J1, J2], [u1, u2], projection),
                                       atol=1e-9)
    assert limited >= 10  # gains of 60 1/s ask for too much at most of these poses


# --- the seed study -------------------------------------------------------------------
FIXED_CASES = ("constant", "sinusoidal", "constant_baxter", "sinusoidal_baxter")


@pytest.mark.parametrize("name", FIXED_CASES)
@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_seed_study_against_fixed_gains(name, projection):
    exp = load_experiment(default_experiment_dir() / f"{name}.toml")
    assert "adaptive" not in exp.data  # the shipped files use the defaults
    exp.data["simulation"]["projection"] = projection
    result, cfg = run_experiment(exp, "fixed")
    fixed = result_metrics(result, cfg)
    converged = 0
    for seed in range(20):
        result, cfg = run_experiment(exp, "adaptive", seed=seed)
        m = result_metrics(result, cfg)
        assert cfg["adaptive"] == {**ADAPTIVE_DEFAULTS, "seed": seed}
        converged += m["converged"]
        assert m["secondary"]["iae_translation"] <= fixed["secondary"]["iae_translation"]
        assert m["primary"]["iae_translation"] <= 1.1 * fixed["primary"]["iae_translation"]
        assert m["velocity_scaled_samples"] == 0  # never more than the joint speed limits
        assert np.all(np.abs(result.qdot) <= make_arm(cfg).model.velocityLimit)
    assert converged >= 19


def test_adaptive_section_validation(tmp_path):
    src = (default_experiment_dir() / "constant.toml").read_text()
    for text, key in (("gain_max = 0", "adaptive.gain_max"),
                      ("gain_max = 1e7", "adaptive.gain_max"),
                      ("rate = -1", "adaptive.rate"), ("tolerance = 'x'", "adaptive.tolerance"),
                      ("integral_time = nan", "adaptive.integral_time"),
                      ("integral_max = -0.1", "adaptive.integral_max"),
                      ("seed = 1.5", "adaptive.seed"), ("limit_joint_speed = 1",
                                                        "adaptive.limit_joint_speed"),
                      ("gian_max = 1", "adaptive.gian_max")):
        path = tmp_path / "bad.toml"
        path.write_text(src + f"\n[adaptive]\n{text}\n")
        with pytest.raises(ConfigError) as info:
            load_experiment(path)
        assert info.value.key == key, text
    path.write_text(src + "\n[adaptive]\nrate = 10.0\nseed = 3\n")
    cfg = load_experiment(path).resolved("adaptive")
    assert cfg["adaptive"] == {**ADAPTIVE_DEFAULTS, "rate": 10.0, "seed": 3}
