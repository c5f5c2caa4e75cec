"""Plant physics: Jacobians, linearisation error, steady cornering, crosswind signs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smpc_gym.vehicle import (
    VEHICLE_PRESETS,
    aero_side_force,
    continuous_jacobian,
    lpv_matrices,
    ltv_matrices,
    rk4_step,
    vehicle_preset,
    vehicle_rhs,
)

KS, KV = np.array([0.0, 1e4]), np.array([0.0, 0.0])


def fd_jacobian(x, u, kappa, wx, wy, p, eps=1e-6):
    J = np.zeros((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = eps
        J[:, j] = (vehicle_rhs(x + d, u, kappa, wx, wy, p) - vehicle_rhs(x - d, u, kappa, wx, wy,
                                                                         p)) / (2 * eps)
    return J


@pytest.mark.parametrize("name", ["car", "bus", "car_oversteer"])
def test_jacobian_matches_finite_differences(name):
    p = VEHICLE_PRESETS[name].as_array()
    x = np.array([24.0, 0.3, 0.05, 0.04, 0.8, 12.0])
    u = np.array([0.03, 0.4])
    J, Ju, Jw = continuous_jacobian(x, u, 0.002, 0.0, 2.0, 6.0, p)
    np.testing.assert_allclose(J, fd_jacobian(x, u, 0.002, 2.0, 6.0, p), atol=1e-5, rtol=1e-5)
    eps = 1e-6
    du = np.array([eps, 0.0])
    fd_u = (vehicle_rhs(x, u + du, 0.002, 2.0, 6.0, p) - vehicle_rhs(x, u - du, 0.002, 2.0, 6.0,
                                                                     p)) / (2 * eps)
    np.testing.assert_allclose(Ju[:, 0], fd_u, atol=1e-5, rtol=1e-5)
    fd_w = (vehicle_rhs(x, u, 0.002, 2.0, 6.0 + eps, p)
            - vehicle_rhs(x, u, 0.002, 2.0, 6.0 - eps, p)) / (2 * eps)
    np.testing.assert_allclose(Jw, fd_w, atol=1e-6, rtol=1e-5)


def test_lpv_equals_jacobian_at_straight_running():
    """Eq. 3.6 is the exact Jacobian at vy = r = e_psi = 0, no wind, straight road."""
    prm = VEHICLE_PRESETS["car"]
    p = prm.as_array()
    dt, vx = 0.05, 20.0
    A, B, _ = lpv_matrices(np.array([vx]), np.array([0.0]), dt, p)
    del p  # the LPV model has no aerodynamic damping: compare without side area
    p_noaero = prm.replace(side_area=1e-9).as_array()
    J, Ju, _ = continuous_jacobian(np.array([vx, 0, 0, 0, 0, 0.0]), np.zeros(2), 0.0, 0.0, 0.0,
                                   0.0, p_noaero)
    np.testing.assert_allclose(A[0], np.eye(6) + dt * J, atol=1e-9)
    np.testing.assert_allclose(B[0], dt * Ju, atol=1e-12)


def test_linearisation_error_small_and_growing_quadratically():
    p = VEHICLE_PRESETS["car"].as_array()
    x0 = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u0 = np.zeros(2)
    A, B, c, _ = ltv_matrices(x0[None], u0[None], np.zeros(1), np.zeros(1), np.zeros(1),
                              np.zeros(1), 0.05, p)
    errs = []
    for scale in (0.01, 0.02, 0.04):
        dx = scale * np.array([1.0, 1.0, 0.3, 0.2, 1.0, 0.0])
        du = scale * np.array([0.1, 1.0])
        exact = x0 + dx + 0.05 * vehicle_rhs(x0 + dx, u0 + du, 0.0, 0.0, 0.0, p)
        lin = A[0] @ (x0 + dx) + B[0] @ (u0 + du) + c[0]
        errs.append(np.abs(exact - lin).max())
    assert errs[0] < 1e-4
    # second-order error: doubling the perturbation roughly quadruples it
    assert 3.0 < errs[1] / errs[0] < 5.0 and 3.0 < errs[2] / errs[1] < 5.0


@pytest.mark.parametrize("name", ["car_understeer", "car_neutral", "car_oversteer", "bus"])
def test_steady_state_yaw_rate_matches_understeer_formula(name):
    prm = VEHICLE_PRESETS[name]
    p = prm.replace(side_area=1e-9).as_array()
    vx, delta = 20.0, 0.01
    x = np.array([vx, 0, 0, 0, 0, 0.0])
    for _ in range(400):  # 20 s to settle
        x = rk4_step(x, np.array([delta, 0.0]), 0.05, 5, KS, KV, 0.0, 0.0, p)
        x[0] = vx  # hold the speed (vy r couples into vx)
        x[3] = 0.0
    r_expected = prm.steady_state_yaw_rate(vx, delta)
    assert x[2] == pytest.approx(r_expected, rel=0.02)


def test_presets_report_steering_characteristics():
    assert VEHICLE_PRESETS["car_understeer"].understeer_gradient > 0
    assert VEHICLE_PRESETS["car_oversteer"].understeer_gradient < 0
    assert abs(VEHICLE_PRESETS["car_neutral"].understeer_gradient) < 1e-9
    assert VEHICLE_PRESETS["car_neutral"].neutral_steer_point == pytest.approx(0.0, abs=1e-9)
    assert VEHICLE_PRESETS["car_oversteer"].critical_speed > 35.0
    assert VEHICLE_PRESETS["bus"].neutral_steer_point == pytest.approx(0.5)


def test_aero_force_small_angle_formula_and_sign():
    prm = VEHICLE_PRESETS["car"]
    p = prm.as_array()
    U, w = 25.0, 1.0
    y = aero_side_force(U, 0.0, 0.0, 0.0, w, p)
    assert y > 0  # wind blowing toward +e_y pushes toward +y
    assert y == pytest.approx(0.5 * prm.rho * prm.side_area * prm.c_y_beta * w * U, rel=0.01)
    assert aero_side_force(U, 0.0, 0.0, 0.0, -w, p) == pytest.approx(-y)


def test_expected_side_force_slope_is_the_best_linear_fit_over_the_winds_spread():
    """Across the saturation of C_y (relative wind angle 22 deg at 25 m/s: w_y = 10.1 m/s) the
    exact slope jumps about 4x; the expected slope equals Cov(Y_w, w) / var(w) of a sampled
    wind (Stein's lemma), and the exact slope at zero spread."""
    from smpc_gym.vehicle.dynamics import expected_side_force_slope, side_force_slope

    p = VEHICLE_PRESETS["bus"].as_array()
    lo, hi = side_force_slope(25.0, 0, 0, 0, 9.5, p), side_force_slope(25.0, 0, 0, 0, 10.7, p)
    assert lo > 3 * hi > 0
    w = 10.0 + 1.2 * np.random.default_rng(0).standard_normal(200_000)
    y = np.array([aero_side_force(25.0, 0.0, 0.0, 0.0, wi, p) for wi in w])
    fit = np.cov(y, w)[0, 1] / np.var(w)
    assert expected_side_force_slope(25.0, 0, 0, 0, 10.0, 1.2, p) == pytest.approx(fit, rel=0.05)
    assert expected_side_force_slope(25.0, 0, 0, 0, 10.0, 0.0, p) == \
        side_force_slope(25.0, 0, 0, 0, 10.0, p)
    J, _, Jw = continuous_jacobian(np.array([25.0, 0, 0, 0, 0, 0]), np.zeros(2), 0, 0, 0,
                                   10.0, p)
    assert Jw[1] == pytest.approx(side_force_slope(25.0, 0, 0, 0, 10.0, p) / p[0])


def _yaw_response(prm, x_cp):
    p = prm.replace(x_cp=x_cp).as_array()
    x = np.array([25.0, 0, 0, 0, 0, 0.0])
    for _ in range(20):  # 1 s, steering fixed straight
        x = rk4_step(x, np.zeros(2), 0.05, 5, KS, KV, 0.0, 10.0, p)
    return x


def test_crosswind_yaw_sign_depends_on_steering_characteristics():
    """docs/model.md, section Wind force: with the wind force at the CoG understeer yaws
    downwind (+r for wind toward +e_y), oversteer into the wind; centre of pressure well
    ahead: all yaw downwind."""
    under = _yaw_response(VEHICLE_PRESETS["car_understeer"], 0.0)
    over = _yaw_response(VEHICLE_PRESETS["car_oversteer"], 0.0)
    assert under[3] > 0 and over[3] < 0
    ahead = {n: _yaw_response(VEHICLE_PRESETS[n], 1.0)[3]
             for n in ("car_understeer", "car_neutral", "car_oversteer")}
    assert all(v > 0 for v in ahead.values())
    assert ahead["car_oversteer"] > ahead["car_neutral"] > ahead["car_understeer"]
    assert under[4] > 0  # every vehicle drifts downwind


def test_unknown_vehicle_rejected_with_allowed_names():
    with pytest.raises(ValueError, match="unknown vehicle 'truck'.*allowed"):
        vehicle_preset("truck")
    with pytest.raises(ValueError, match="m must be a finite positive"):
        vehicle_preset("car", m=-1.0)


@settings(max_examples=60, deadline=None, derandomize=True)  # CI: the same examples
@given(vx=st.floats(0.0, 40.0), vy=st.floats(-2, 2), r=st.floats(-1, 1),
       ep=st.floats(-1.0, 1.0), delta=st.floats(-0.4, 0.4), ax=st.floats(-6, 2),
       wy=st.floats(-30, 30))
def test_plant_invariants(vx, vy, r, ep, delta, ax, wy):
    """Finite, no reversing, s independent of the (straight) road position, mirror symmetry."""
    p = VEHICLE_PRESETS["car"].as_array()
    x = np.array([vx, vy, r, ep, 0.5, 3.0])
    y = rk4_step(x, np.array([delta, ax]), 0.05, 5, KS, KV, 0.0, wy, p)
    assert np.all(np.isfinite(y)) and y[0] >= 0.0
    xs = x.copy()
    xs[5] = 100.0
    ys = rk4_step(xs, np.array([delta, ax]), 0.05, 5, KS, KV, 0.0, wy, p)
    np.testing.assert_allclose(ys[:5], y[:5], atol=1e-9)
    xm = np.array([vx, -vy, -r, -ep, -0.5, 3.0])
    ym = rk4_step(xm, np.array([-delta, ax]), 0.05, 5, KS, KV, 0.0, -wy, p)
    # atol 1e-8: floating-point asymmetry at the low-speed guard (vx = 0) reached 1.03e-9
    np.testing.assert_allclose(ym[[1, 2, 3, 4]], -y[[1, 2, 3, 4]], atol=1e-8)
    np.testing.assert_allclose(ym[[0, 5]], y[[0, 5]], atol=1e-9)


# --- exact discretisation (docs/model.md, section Discretisation) ----------------------------
def test_zero_order_hold_equals_scipy_matrix_exponential():
    """The compiled ZOH of the LPV model and of the LTV linearisation equals scipy's expm of the
    augmented matrix [[J, G], [0, 0]] dt (an independent computation), at every speed."""
    import scipy.linalg

    from smpc_gym.vehicle.dynamics import continuous_jacobian, lpv_continuous, vehicle_rhs

    rng = np.random.default_rng(3)
    dt = 0.05
    for name in ("car", "bus", "car_oversteer"):
        p = VEHICLE_PRESETS[name].as_array()
        for v in (3.0, 10.0, 25.0, 40.0):  # above the low-speed guard vx_min
            Ac, Bc, Ec = lpv_continuous(v, 0.003, p)
            M = np.zeros((9, 9))
            M[:6, :6], M[:6, 6:8], M[:6, 8] = Ac, Bc, Ec
            ref = scipy.linalg.expm(M * dt)
            A, B, E = lpv_matrices(np.array([v]), np.array([0.003]), dt, p, True)
            np.testing.assert_allclose(A[0], ref[:6, :6], atol=1e-6)
            np.testing.assert_allclose(B[0], ref[:6, 6:8], atol=1e-6 * np.abs(ref[:6, 6:8]).max())
            np.testing.assert_allclose(E[0], ref[:6, 8], atol=1e-6 * np.abs(ref[:6, 8]).max())
        for _ in range(50):
            x = np.array([rng.uniform(3, 40), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3),
                          rng.uniform(-0.2, 0.2), rng.uniform(-3, 3), rng.uniform(0, 100)])
            u = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-3, 2)])
            kap, dk, wy = rng.uniform(-0.01, 0.01), rng.uniform(-1e-4, 1e-4), rng.uniform(-9, 9)
            J, Ju, Jw = continuous_jacobian(x, u, kap, dk, 0.0, wy, p)
            d = vehicle_rhs(x, u, kap, 0.0, wy, p) - J @ x - Ju @ u
            M = np.zeros((10, 10))
            M[:6, :6], M[:6, 6:8], M[:6, 8], M[:6, 9] = J, Ju, d, Jw
            ref = scipy.linalg.expm(M * dt)
            A, B, c, Ew = ltv_matrices(x[None], u[None], np.array([kap]), np.array([dk]),
                                       np.zeros(1), np.array([wy]), dt, p, True)
            for got, want in ((A[0], ref[:6, :6]), (B[0], ref[:6, 6:8]), (c[0], ref[:6, 8]),
                              (Ew[0], ref[:6, 9])):
                np.testing.assert_allclose(got, want, atol=1e-6 * max(np.abs(want).max(), 1e-9))


def test_exact_discretisation_follows_the_plant_where_euler_does_not():
    """One control step from a turning state: the exact model's prediction lands within
    0.1 mm/s of the fine RK4 plant in every state; Euler's is off by millimetres per second."""
    p = VEHICLE_PRESETS["car"].as_array()
    x = np.array([25.0, 0.3, 0.05, 0.02, 0.5, 0.0])
    u = np.array([0.01, 0.5])
    ks, kv = np.zeros(1), np.zeros(1)
    truth = rk4_step(x, u, 0.05, 50, ks, kv, 0.0, 3.0, p)
    err = {}
    for exact in (False, True):
        A, B, c, _ = ltv_matrices(x[None], u[None], np.zeros(1), np.zeros(1), np.zeros(1),
                                  np.full(1, 3.0), 0.05, p, exact)
        err[exact] = np.abs(A[0] @ x + B[0] @ u + c[0] - truth).max()
    assert err[True] < 1e-4
    assert err[False] > 3e-3


def test_shipped_mismatch_files_regenerate():
    """Thesis 3.1.8: re-estimating Sigma_w with the shipped seed and sample count gives the
    shipped files, for every preset and both discretisations."""
    from smpc_gym.vehicle.noise import MismatchNoise, estimate_mismatch, noise_file

    for name, params in VEHICLE_PRESETS.items():
        for exact in (True, False):
            shipped = MismatchNoise.from_json(noise_file(name, 0.05, exact).read_text())
            assert shipped.discretisation == ("exact" if exact else "euler")
            fresh = estimate_mismatch(params, 0.05, shipped.n_samples, 0, exact=exact)
            scale = np.abs(shipped.sigma_w).max()
            np.testing.assert_allclose(fresh.sigma_w, shipped.sigma_w, rtol=1e-6, atol=1e-9 * scale)
            np.testing.assert_allclose(fresh.mu, shipped.mu, rtol=1e-6, atol=1e-12)
    # the exact model's one-step lateral mismatch is far below Euler's (its discretisation
    # error was most of the thesis's Sigma_w)
    ex = MismatchNoise.from_json(noise_file("car", 0.05, True).read_text())
    eu = MismatchNoise.from_json(noise_file("car", 0.05, False).read_text())
    assert ex.sigma_w[1, 1] < 0.01 * eu.sigma_w[1, 1]
