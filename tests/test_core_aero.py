"""The unsteady yaw moment filter against eq. (5) with the corrected coefficient scaling: Table 1 read in full-scale
seconds and the linear law (:data:`EQ5`), the filter this closed form states; the default's model-scale time base
and saturated law are checked against their own statements in tests/test_yaw_laws.py."""

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.load.aero import box_aero_one, yaw_transfer_function
from conex_jsb.load.model import kernel_params
from conex_jsb.units import kt_to_fps

EQ5 = {"aero.unsteady_yaw.time_base": "full-scale", "aero.unsteady_yaw.law": "linear"}
UY = load_config("conex-2k", overrides=EQ5).aero.unsteady_yaw


def corrected_eq5(omega, v_kt):
    """Paper eq. (4) at V: every coefficient of s^k scaled by (V_ref/V)^k (docs/model.md's correction of eq. 5)."""
    k = UY.v_ref_kt / v_kt
    s = 1j * omega
    num = UY.a2_s2_per_deg * k ** 2 * s ** 2 + UY.a1_s_per_deg * k * s + UY.a0_per_deg
    den = UY.b2_s2 * k ** 2 * s ** 2 + UY.b1_s * k * s + UY.b0
    return num / den


def kernel_state_space(ap, v_fps):
    """(A, B, C, D) of the filter as the simulation kernel evaluates it (exactly linear parts extracted)."""
    def run(beta_deg, x1, x2, unsteady):
        v_air = np.array([v_fps * np.cos(np.radians(beta_deg)), v_fps * np.sin(np.radians(beta_deg)), 0.0])
        f, m = np.zeros(3), np.zeros(3)
        x1d, x2d, cn = box_aero_one(v_air, v_fps, x1, x2, ap._replace(unsteady=unsteady), f, m, np.zeros(3))
        return np.array([x1d, x2d]), cn

    beta = 1.0
    a = np.column_stack([run(0.0, 1.0, 0.0, 1.0)[0], run(0.0, 0.0, 1.0, 1.0)[0]])
    b = run(beta, 0.0, 0.0, 1.0)[0] / beta
    c = np.array([run(0.0, 1.0, 0.0, 1.0)[1], run(0.0, 0.0, 1.0, 1.0)[1]])
    d = (run(beta, 0.0, 0.0, 1.0)[1] - run(beta, 0.0, 0.0, 0.0)[1]) / beta
    return a, b, c, d


@pytest.mark.parametrize("v_kt", [30.0, 60.0, 105.0])
def test_unsteady_filter_matches_corrected_eq5(v_kt):
    ap = kernel_params(load_config("conex-2k", overrides=EQ5)).aero
    omega = np.logspace(-2, 2, 200)
    expected = corrected_eq5(omega, v_kt)
    a, b, c, d = kernel_state_space(ap, kt_to_fps(v_kt))
    h = np.array([c @ np.linalg.solve(1j * w * np.eye(2) - a, b) + d for w in omega])
    simulated = UY.a0_per_deg + h  # the static curve's slope at beta = 0 is a0
    assert np.max(np.abs(simulated - expected) / np.abs(expected)) < 1e-9
    assert np.max(np.abs(yaw_transfer_function(kt_to_fps(v_kt), ap, omega) - expected) / np.abs(expected)) < 1e-9


def test_filter_is_not_the_printed_eq5():
    """The printed eq. (5) squares (a2 V_ref/V); at V != V_ref the corrected form differs from it."""
    v_kt, omega = 105.0, np.array([3.0])
    k = UY.v_ref_kt / v_kt
    s = 1j * omega
    printed = ((UY.a2_s2_per_deg * k) ** 2 * s ** 2 + UY.a1_s_per_deg * k * s + UY.a0_per_deg) / (
        (UY.b2_s2 * k) ** 2 * s ** 2 + UY.b1_s * k * s + 1)
    ap = kernel_params(load_config("conex-2k", overrides=EQ5)).aero
    assert abs(yaw_transfer_function(kt_to_fps(v_kt), ap, omega)[0] - printed[0]) > 1e-4


def test_static_yaw_moment_is_weathercock_stable():
    """Positive sideslip (air from the right) gives a positive (nose-right) yaw moment with a0 > 0."""
    ap = kernel_params(load_config("conex-2k", overrides={"aero.model": "static"})).aero
    v = 100.0
    v_air = np.array([v * np.cos(0.1), v * np.sin(0.1), 0.0])
    f, m = np.zeros(3), np.zeros(3)
    _, _, cn = box_aero_one(v_air, v, 0.0, 0.0, ap, f, m, np.zeros(3))
    a0_rad = np.degrees(UY.a0_per_deg)
    assert cn == pytest.approx(0.5 * a0_rad * np.sin(0.2))
    assert m[2] == pytest.approx(0.5 * ap.rho_slug_ft3 * v * v * ap.s_ref_ft2 * ap.l_ref_ft * cn)
    assert f[1] < 0.0  # cross-flow drag opposes the side velocity


def test_rate_damping_is_absent_by_default_and_opposes_rotation():
    cfg = load_config("conex-2k")
    ap = kernel_params(cfg).aero
    assert np.all(ap.rate_damping == 0.0)
    damped = kernel_params(load_config("conex-2k", overrides={"aero.rate_damping_yaw_per_rad": -0.5})).aero
    v_air = np.array([100.0, 0.0, 0.0])
    omega = np.array([0.0, 0.0, 0.2])
    m0, m1 = np.zeros(3), np.zeros(3)
    box_aero_one(v_air, 100.0, 0.0, 0.0, ap, np.zeros(3), m0, omega)
    box_aero_one(v_air, 100.0, 0.0, 0.0, damped, np.zeros(3), m1, omega)
    qsl = 0.5 * ap.rho_slug_ft3 * 100.0 ** 2 * ap.s_ref_ft2 * ap.l_ref_ft
    assert m1[2] - m0[2] == pytest.approx(qsl * -0.5 * 0.2 * ap.l_ref_ft / 200.0)


def test_side_force_slope_is_absent_in_the_reference_preset_and_linear_in_small_sideslip():
    """docs/model.md's cross-flow drag has zero side-force slope at beta = 0 (the reference preset keeps it absent;
    the calibrated default carries one); the CY_beta term adds qbar S_ref CY_beta beta for small beta (opposing
    the side velocity when negative), nothing at 90 deg, and acts at the box centre (a roll moment with the
    c.g. below it)."""
    cfg = load_config("conex-2k-reference")
    ap = kernel_params(cfg).aero
    assert ap.side_force_slope_per_rad == 0.0 and cfg.aero.side_force_slope_per_rad == 0.0
    assert load_config("conex-2k").aero.side_force_slope_per_rad < 0.0
    cy = -0.6
    low_cg = {"load.cg_below_centre_ft": 0.5}         # the 2K's c.g. is at the centre; lower it to see the moment
    ap = kernel_params(load_config("conex-2k-reference", overrides=low_cg)).aero
    sloped = kernel_params(load_config("conex-2k-reference",
                                       overrides={**low_cg, "aero.side_force_slope_per_rad": cy})).aero
    v = 150.0

    def forces(params, beta_rad):
        v_air = np.array([v * np.cos(beta_rad), v * np.sin(beta_rad), 0.0])
        f, m = np.zeros(3), np.zeros(3)
        box_aero_one(v_air, v, 0.0, 0.0, params, f, m, np.zeros(3))
        return f, m

    beta = 1e-3
    f0, m0 = forces(ap, beta)
    f1, m1 = forces(sloped, beta)
    qbar = 0.5 * ap.rho_slug_ft3 * v * v
    assert f0[1] == pytest.approx(-0.5 * ap.rho_slug_ft3 * ap.area_ft2[1] * ap.cd[1] * (v * beta) ** 2, rel=1e-3)
    assert f1[1] - f0[1] == pytest.approx(qbar * ap.s_ref_ft2 * cy * beta, rel=1e-5)
    dz_cp = ap.r_cp_l_ft[2]                       # box centre above the c.g.: negative z
    assert dz_cp < 0 and m1[0] - m0[0] == pytest.approx(-dz_cp * (f1[1] - f0[1]), rel=1e-9)
    f90a, _ = forces(ap, np.pi / 2)
    f90b, _ = forces(sloped, np.pi / 2)
    assert f90b[1] == pytest.approx(f90a[1], rel=1e-12)


def test_printed_eq5_squares_the_second_order_coefficients():
    """eq. (5) as printed: a2' = (a2 k)^2, b2' = (b2 k)^2, a1' = a1 k, b1' = b1 k; consistent: a_k k^k."""
    from conex_jsb.load.aero import yaw_filter_coefficients
    cons = kernel_params(load_config("conex-2k", overrides={"aero.unsteady_yaw.scaling": "consistent"})).aero
    prin = kernel_params(load_config("conex-2k", overrides={"aero.unsteady_yaw.scaling": "printed"})).aero
    v = 2.0 * cons.v_ref_fps                        # k = 1/2
    b2c, b1c, dc, _ = yaw_filter_coefficients(v, cons)
    b2p, b1p, dp, _ = yaw_filter_coefficients(v, prin)
    assert b2c == pytest.approx(UY.b2_s2 / 4) and b1c == pytest.approx(UY.b1_s / 2) == b1p
    assert b2p == pytest.approx((UY.b2_s2 / 2) ** 2)
    assert dp == pytest.approx(((UY.a2_s2_per_deg / 2) ** 2 - UY.a0_per_deg * b2p) / b2p)
    assert dc == pytest.approx((UY.a2_s2_per_deg - UY.a0_per_deg * UY.b2_s2) / UY.b2_s2)
    # both keep the static slope a0 at DC
    for ap in (cons, prin):
        assert yaw_transfer_function(v, ap, np.array([0.0]))[0].real == pytest.approx(UY.a0_per_deg)
