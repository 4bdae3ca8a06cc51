"""Actuators and sensors of the 3-DOF helicopter: thrust map (9)-(10), saturation, encoders,
measurement noise (issue 2 items 4 and 10)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from helilab.errors import ConfigurationError, ParameterError
from helilab.loops import quanser3dof as q3
from helilab.plants.quanser3dof import F_TILDE_MAX, F_TILDE_MIN, ThrustMap, thrust_map
from helilab.sim import blocks

H = thrust_map("reference-code")


def _one_sided(h, V, d):
    """Value and slope of ``h`` just left and just right of ``V`` (step ``d``)."""
    left = (h(V - d), (h(V - d) - h(V - 2 * d)) / d)
    right = (h(V + d), (h(V + 2 * d) - h(V + d)) / d)
    return left, right


@pytest.mark.parametrize("V", [2.0, -1.0])
def test_thrust_map_is_c1_at_the_breakpoints(V):
    d = 1e-7
    (fl, sl), (fr, sr) = _one_sided(H, V, d)
    assert fl == pytest.approx(float(H(V)), abs=1e-7)
    assert fr == pytest.approx(float(H(V)), abs=1e-7)
    assert sl == pytest.approx(sr, rel=1e-5)
    # slope from the quadratic piece 2 p1 V equals the linear piece's p2 exactly
    p1, p2 = (H.p1_plus, H.p2_plus) if V > 0 else (H.p1_minus, H.p2_minus)
    assert 2 * p1 * V == pytest.approx(p2, rel=1e-15)
    assert sr == pytest.approx(p2, rel=1e-5)
    # the thresholds of scaled_force_2_voltage are h~ at the breakpoints (spec §3.3)
    assert float(H(V)) == pytest.approx(0.1111111111111111 if V > 0 else -0.012054150740827272,
                                        rel=1e-15)


def test_paper_table_I_rounding_breaks_c1_slightly():
    """Table I's 3-decimal coefficients leave a small jump at V = 2 (documented)."""
    P = thrust_map("paper")
    (fl, _), (fr, _) = _one_sided(P, 2.0, 1e-9)
    assert fr - fl == pytest.approx(0.111 - 0.112, abs=1e-6)
    assert 2 * P.p1_plus * 2 != P.p2_plus


def test_thrust_map_coefficients_of_the_reference_code():
    assert (H.p1_plus, H.p2_plus, H.p3_plus) == (1 / 36, 1 / 9, -1 / 9)
    assert (H.p1_minus, H.p2_minus, H.p3_minus) == (
        -0.012054150740827272, 0.024108301481654545, 0.012054150740827272)
    assert (H.v_sn, H.v_sp) == (-1.0, 2.0)


def test_inverse_round_trip():
    f = np.linspace(-0.23, 1.0, 2001)
    np.testing.assert_allclose(H(H.inverse(f)), f, atol=1e-15, rtol=1e-14)
    V = np.linspace(-10.0, 10.0, 2001)
    np.testing.assert_allclose(H.inverse(H(V)), V, atol=1e-7)  # sqrt branch near 0
    V_far = V[np.abs(V) > 0.1]
    np.testing.assert_allclose(H.inverse(H(V_far)), V_far, rtol=1e-12)
    # eq. (9): v = 1/2 h~^-1(f~), and the motor force is h~(2 v)
    v = H.voltage(f)
    np.testing.assert_allclose(v, 0.5 * H.inverse(f), rtol=0, atol=0)
    np.testing.assert_allclose(H.force(v), f, atol=1e-15, rtol=1e-14)


def test_strictly_increasing():
    V = np.linspace(-12, 12, 24001)
    assert np.all(np.diff(H(V)) > 0)


def test_scaled_force_range_for_plus_minus_five_volts():
    v = np.linspace(-5.0, 5.0, 10001)
    f = H.force(v)
    # exact coefficients: [h(-10), h(10)] = [-0.22903, 1.0]
    assert f.min() == pytest.approx(0.024108301481654545 * -10 + 0.012054150740827272, rel=1e-15)
    assert f.max() == pytest.approx(1.0, rel=1e-15)
    # Table I rounding gives the [-0.228, 0.999] of the seed notes
    fp = thrust_map("paper").force(v)
    assert (fp.min(), fp.max()) == (pytest.approx(-0.228), pytest.approx(0.999))
    # so f~ in [-0.228, 0.999] is reachable within +-5 V, and the saturation bounds too
    assert f.min() <= -0.228 and f.max() >= 0.999


def test_saturation_limits_are_about_five_volts():
    # spec §3.1 (DERIVED): [-0.23, 1] <-> v in [-5.0201411104183515, 5.000000000000001] V
    assert (F_TILDE_MIN, F_TILDE_MAX) == (-0.23, 1.0)
    assert float(H.voltage(F_TILDE_MIN)) == pytest.approx(-5.0201411104183515, rel=1e-14)
    assert float(H.voltage(F_TILDE_MAX)) == pytest.approx(5.000000000000001, rel=1e-14)


def test_thrust_map_rejects_non_physical_coefficients():
    with pytest.raises(ParameterError, match="p1_minus"):
        ThrustMap(p1_minus=0.01)
    with pytest.raises(ParameterError, match="v_sp"):
        ThrustMap(v_sp=float("nan"))


# ---------------------------------------------------------------------------- encoders
def _measure(values, q):
    p = blocks.pack_quantising_sensor([0, 1, 2], [q] * 3)
    y = np.zeros(3)
    blocks.quantising_sensor(0.0, np.asarray(values, float), np.zeros(3), p, y)
    return y


def test_encoder_steps():
    assert q3.ENCODER_STEPS == {"0.0015": 0.0015, "4096": 2 * math.pi / 4096,
                                "8192": 2 * math.pi / 8192}
    for q in q3.ENCODER_STEPS.values():
        x = np.random.default_rng(0).uniform(-3, 3, size=(50, 3))
        for row in x:
            y = _measure(row, q)
            k = y / q
            np.testing.assert_allclose(k, np.round(k), atol=1e-9)  # a whole number of steps
            assert np.all(np.abs(y - row) <= q / 2 + 1e-15)


def test_quantiser_rounds_halves_away_from_zero():
    q = 0.0015
    # MATLAB round: +-0.5 -> +-1, +-1.5 -> +-2, +-2.5 -> +-3 (numpy rounds halves to even)
    y = _measure([0.5 * q, -0.5 * q, 2.5 * q], q)
    np.testing.assert_allclose(y / q, [1, -1, 3], atol=1e-12)
    y = _measure([1.5 * q, -2.5 * q, 0.49 * q], q)
    np.testing.assert_allclose(y / q, [2, -3, 0], atol=1e-12)
    assert np.round(2.5) == 2.0  # the numpy convention this is not
    # q = 0 disables the quantiser
    np.testing.assert_array_equal(_measure([0.1234, -1e-9, 2.0], 0.0), [0.1234, -1e-9, 2.0])


def test_setup_uses_the_chosen_encoder_step():
    for q in q3.ENCODER_STEPS.values():
        loop = q3.build_loop(q3.Setup(encoder_step=q))
        np.testing.assert_array_equal(loop.sensor_params, [3, 0, 1, 2, q, q, q])
    with pytest.raises(ConfigurationError):
        q3.Setup(encoder_step=-0.001)


# ------------------------------------------------------------------- closed-loop signals
@pytest.fixture(scope="module")
def short_run():
    return q3.run(q3.Setup(method="rk3"), duration=3.0)


def test_forces_and_voltages_are_logged_beside_the_scaled_forces(short_run):
    df = short_run.trajectory
    c = q3.mechanical_params("reference-code").c
    np.testing.assert_allclose(df["f1"], c * df["f1_tilde"], rtol=1e-15)
    np.testing.assert_allclose(df["f2"], c * df["f2_tilde"], rtol=1e-15)
    np.testing.assert_allclose(df["v1"], H.voltage(df["f1_tilde"]), rtol=1e-15)
    np.testing.assert_allclose(df["v2"], H.voltage(df["f2_tilde"]), rtol=1e-15)
    # f~ is the saturated command; the command itself is kept beside it
    np.testing.assert_allclose(df["f1_tilde"], np.clip(df["f1_tilde_cmd"], -0.23, 1.0))
    assert df["f1_tilde"].between(-0.23, 1.0).all() and df["v1"].abs().max() <= 5.03
    # the plant sees f = c sat(f~) (the actuator output)
    np.testing.assert_allclose(short_run.sim.u_act, c * short_run.sim.u_sat, rtol=1e-15)


def test_saturation_is_applied_and_counted():
    tight = q3.Setup(method="rk3", f_tilde_limits=(-0.1, 0.3))
    res = q3.run(tight, duration=3.0)
    df = res.trajectory
    assert df["f1_tilde"].max() <= 0.3 and df["f2_tilde"].min() >= -0.1
    frac = res.metrics["saturation_fraction"]
    cmd = df[["f1_tilde_cmd", "f2_tilde_cmd"]].to_numpy()
    expected = np.mean((cmd < -0.1) | (cmd > 0.3), axis=0)
    assert (frac["f1"], frac["f2"]) == pytest.approx(tuple(expected))
    assert max(frac.values()) > 0.05


def test_noise_is_seeded_and_reproducible():
    noisy = q3.Setup(method="rk3", noise_std=5e-4)
    a = q3.run(noisy, seed=7, duration=1.0).trajectory
    b = q3.run(noisy, seed=7, duration=1.0).trajectory
    c = q3.run(noisy, seed=8, duration=1.0).trajectory
    clean = q3.run(dataclasses.replace(noisy, noise_std=0.0), duration=1.0).trajectory
    assert a.equals(b)
    assert not np.allclose(a["lambda_hat"], c["lambda_hat"], atol=1e-6)
    assert not np.allclose(a["lambda_hat"], clean["lambda_hat"], atol=1e-6)
    # noise enters through the measurement only: the observer sees it, the plant through u
    assert np.abs(a["theta_hat"] - clean["theta_hat"]).max() > 1e-5
    with pytest.raises(ConfigurationError, match="seed"):
        q3.run(noisy, duration=0.1)
