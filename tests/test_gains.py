"""Gain providers: FixedGain and NI-PID (eqs. 5-8), by hand and re-implemented."""

import numpy as np
import pytest

from pinodual import NIPID, FixedGain, GainError, GainProvider


def test_fixed_gain_forms():
    e = np.array([1.0, -2.0, 3.0])
    np.testing.assert_array_equal(FixedGain(2.0)(e, 0.01), 2 * e)
    np.testing.assert_array_equal(FixedGain([1, 2, 3])(e, 0.01), [1, -4, 9])
    M = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(FixedGain(M)(e, 0.01), M @ e)
    assert isinstance(FixedGain(1.0), GainProvider)
    for bad in (-1.0, [1, -1], np.nan, np.ones((2, 3)), np.ones((2, 2, 2))):
        with pytest.raises(GainError):
            FixedGain(bad)


def test_nipid_hand_computed_three_steps():
    # K = 0.1, eta = (0.1, 0.2, 0.3), w(0) = (0.2, 0.5, 0.3), e = 1.0, 0.5, 0.2.
    # step 1: y = (1, 1, 1), omega = w / 1.0, u = 0.1 * 1.0 = 0.1,
    #         w = (0.2 + 0.1*1*0.1*1, 0.5 + 0.2*0.1, 0.3 + 0.3*0.1) = (0.21, 0.52, 0.33)
    # step 2: y = (0.5, -0.5, -1.5), sum|w| = 1.06, w.y = -0.65,
    #         u = 0.1 + 0.1 * (-0.65 / 1.06) = 0.0386792452830189,
    #         e u = 0.0193396226415094,
    #         w = (0.21 + 0.1*0.0193396*0.5, 0.52 - 0.2*0.0193396*0.5, 0.33 - 0.3*0.0193396*1.5)
    # step 3: y = (0.2, -0.3, 0.2)
    g = NIPID(1, 0.1, eta_i=0.1, eta_p=0.2, eta_d=0.3, weights=[[0.2, 0.5, 0.3]])
    u1 = g(np.array([1.0]), 0.01)
    np.testing.assert_allclose(u1, [0.1], rtol=1e-15)
    np.testing.assert_allclose(g.weights, [[0.21, 0.52, 0.33]], rtol=1e-15)
    u2 = g(np.array([0.5]), 0.01)
    np.testing.assert_allclose(u2, [0.1 + 0.1 * (-0.65 / 1.06)], rtol=1e-14)
    np.testing.assert_allclose(u2, [0.0386792452830189], rtol=1e-13)
    np.testing.assert_allclose(
        g.weights, [[0.2109669811320755, 0.518066037735849, 0.3212971698113207]], rtol=1e-13
    )
    w = g.weights[0]
    u3_expected = u2[0] + 0.1 * (w[0] * 0.2 + w[1] * -0.3 + w[2] * 0.2) / np.abs(w).sum()
    u3 = g(np.array([0.2]), 0.01)
    np.testing.assert_allclose(u3, [u3_expected], rtol=1e-14)
    np.testing.assert_allclose(u3, [0.03401718932577274], rtol=1e-13)


def _reference_nipid(errors, w0, K, eta_i, eta_p, eta_d):
    """Eqs. (5)-(8) component by component with plain Python floats."""
    steps, dim = errors.shape
    w = [list(map(float, row)) for row in w0]
    e1 = [0.0] * dim
    e2 = [0.0] * dim
    u_prev = [0.0] * dim
    out_u = np.zeros((steps, dim))
    out_w = np.zeros((steps, dim, 3))
    for k in range(steps):
        for j in range(dim):
            e = float(errors[k, j])
            y1 = e
            y2 = e - e1[j]
            y3 = e - 2.0 * e1[j] + e2[j]
            s = abs(w[j][0]) + abs(w[j][1]) + abs(w[j][2])
            du = K * (w[j][0] / s * y1 + w[j][1] / s * y2 + w[j][2] / s * y3)
            u = u_prev[j] + du
            w[j][0] += eta_i * e * u * y1
            w[j][1] += eta_p * e * u * y2
            w[j][2] += eta_d * e * u * y3
            e2[j], e1[j], u_prev[j] = e1[j], e, u
            out_u[k, j] = u
            out_w[k, j] = w[j]
    return out_u, out_w


def test_nipid_matches_reimplementation_over_50_random_steps(rng):
    dim = 6
    w0 = rng.uniform(0, 1, (dim, 3))
    errors = rng.normal(0, 0.3, (50, dim))
    K, ei, ep, ed = 0.7, 0.3, 0.8, 0.05
    g = NIPID(dim, K, ei, ep, ed, weights=w0)
    ref_u, ref_w = _reference_nipid(errors, w0, K, ei, ep, ed)
    for k in range(50):
        u = g(errors[k], 0.01)
        np.testing.assert_allclose(u, ref_u[k], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(g.weights, ref_w[k], rtol=1e-12, atol=1e-14)


def test_nipid_default_weights_come_from_seed():
    a = NIPID(6, 1.0, 0.1, 0.1, 0.1, seed=7)
    expected = np.random.default_rng(7).uniform(0.0, 1.0, size=(6, 3))
    np.testing.assert_array_equal(a.weights, expected)
    assert np.all((a.weights >= 0) & (a.weights < 1))


def test_nipid_reset_restores_initial_state(rng):
    g = NIPID(3, 0.5, 0.2, 0.2, 0.2, seed=3)
    errs = rng.normal(size=(10, 3))
    first = [g(e, 0.01).copy() for e in errs]
    g.reset()
    second = [g(e, 0.01).copy() for e in errs]
    np.testing.assert_array_equal(first, second)


def test_nipid_zero_weight_sum_raises():
    g = NIPID(2, 0.5, 0.1, 0.1, 0.1, weights=[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(GainError, match=r"component\(s\) \[0\]"):
        g(np.array([0.1, 0.1]), 0.01)


def test_nipid_options():
    g = NIPID(1, 1.0, 0.0, 0.0, 0.0, weights=[[0.0, 1.0, 0.0]], history="first")
    # with the history started at e(0), y2 = 0 on the first step: no kick
    assert g(np.array([0.5]), 0.01)[0] == 0.0
    h = NIPID(1, 1.0, 0.0, 0.0, 0.0, weights=[[1.0, 0.0, 0.0]], u_max=0.3)
    for _ in range(5):
        u = h(np.array([0.2]), 0.01)
    assert u[0] == pytest.approx(0.3)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(dim=0),
        dict(gain=-1.0),
        dict(gain=0.0),
        dict(eta_i=-0.1),
        dict(eta_p=np.nan),
        dict(weights=np.ones((2, 3))),
        dict(weights=[[np.inf, 0, 0]] * 3),
        dict(history="later"),
        dict(u_max=0.0),
    ],
)
def test_nipid_rejects_bad_parameters(kwargs):
    args = dict(dim=3, gain=1.0, eta_i=0.1, eta_p=0.1, eta_d=0.1)
    args.update(kwargs)
    with pytest.raises(GainError):
        NIPID(**args)


def test_nipid_rejects_wrong_error_shape():
    with pytest.raises(GainError):
        NIPID(3, 1.0, 0.1, 0.1, 0.1, seed=0)(np.zeros(2), 0.01)
