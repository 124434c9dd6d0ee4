"""The linear model of the coupled aircraft + autopilot + load (conex_jsb.host.linearize) against the nonlinear
coupled flight (real JSBSim, the core's load) and, with the airframe locked, against the isolated load."""

import math

import control
import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.host.flight import fly_with_load
from conex_jsb.host.linearize import AC_STATES, AP_STATES, OUTPUTS, linearize_coupled

AIRSPEED_KT = 80.0
DOUBLET_FT = 0.003          # small: the load's response stays ~0.04 deg, far inside the LCO (about 3 deg)
DURATION_S = 10.0
# a lateral hook doublet moves these at first order; the longitudinal channels only at second order
# (the trim is symmetric), where the linear model rightly predicts nothing
LATERAL = ("p_radps", "r_radps", "psi_rad", "phi_rad", "v_fps", "y_ft", "phi_fwd_rad", "phi_rear_rad",
           "T1_lb", "T2_lb", "T3_lb", "T4_lb", "beta_rad", "y_hook_fwd_ft",
           "ac_y_ft", "ac_v_fps", "ac_p_radps", "ac_r_radps", "ac_phi_rad", "ac_psi_rad")
TOLERANCE = 0.10            # of each channel's peak (the requirement)


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def _airframe(fdm) -> list[float]:
    a = fdm.airframe_state()
    return [*a.r_e_ft, fdm.get("u_b_fps"), fdm.get("v_b_fps"), fdm.get("w_b_fps"), *a.omega_b_radps,
            fdm.get("phi_rad"), fdm.get("theta_rad"), math.remainder(fdm.get("psi_rad"), 2 * math.pi)]


def _fly(cfg, amplitude_ft: float, linearize: bool):
    fdm, _res, load = fly_with_load(AIRSPEED_KT, cfg)
    lm = linearize_coupled(fdm, load, AIRSPEED_KT) if linearize else None
    n = int(round(DURATION_S / fdm.dt_s))
    u, rows = np.zeros(n), []
    for k in range(n):
        t = k * fdm.dt_s
        u[k] = amplitude_ft if 0.5 <= t < 1.5 else -amplitude_ft if 1.5 <= t < 2.5 else 0.0
        load.step(y_cmd_ft=float(u[k]))
        fdm.run()
        o = load.outputs().as_dict()
        rows.append([o[name] for name in OUTPUTS[:-len(AC_STATES)]] + _airframe(fdm))
    return np.array(rows), u, lm, fdm.dt_s


def test_coupled_model_predicts_a_small_hook_doublet_at_80kt(cfg):
    y_doublet, u, lm, dt = _fly(cfg, DOUBLET_FT, linearize=True)
    y_still, _, _, _ = _fly(cfg, 0.0, linearize=False)
    dy = y_doublet - y_still            # what the doublet did (the trim's own tiny residual drift removed)
    sysd = control.c2d(lm.sys, dt, "zoh")
    r = control.forced_response(sysd, U=np.append(u, 0.0), return_x=True)
    # row k of the flight: the state after step k with the command held over it
    y_lin = (np.asarray(sysd.C) @ np.asarray(r.states)[:, 1:] + np.asarray(sysd.D) @ u[None, :]).T
    report, worst = [], 0.0
    for name in LATERAL:
        i = OUTPUTS.index(name)
        peak = float(np.max(np.abs(dy[:, i])))
        dev = float(np.max(np.abs(dy[:, i] - y_lin[:, i])))
        assert peak > 0.0, name
        worst = max(worst, dev / peak)
        report.append(f"{name}: worst deviation {dev:.3g} = {dev / peak:.1%} of the peak {peak:.3g}")
    print("\n".join(report))
    assert worst <= TOLERANCE, "\n".join(report)
    # the response is really dynamic: the load's yaw swings back and forth, more than the hook's own motion
    i = OUTPUTS.index("psi_rad")
    assert np.sum(np.diff(np.sign(dy[int(3 / dt):, i])) != 0) >= 4


def test_locked_airframe_load_modes_equal_the_isolated_load(cfg):
    fdm, _res, load = fly_with_load(AIRSPEED_KT, cfg)
    lm = linearize_coupled(fdm, load, AIRSPEED_KT, lock_airframe=True)
    iso = np.linalg.eigvals(lm.isolated.abcd[0])
    iso = iso[iso.imag >= -1e-9]
    load_modes = [m for m in lm.modes() if m.owner == "load"]
    assert len(load_modes) == len(iso)
    lines, worst = [], 0.0
    for m in load_modes:
        j = int(np.argmin(np.abs(iso - m.eigenvalue)))
        rel = abs(iso[j] - m.eigenvalue) / abs(iso[j])
        worst = max(worst, rel)
        lines.append(f"{m.name}: coupled {m.eigenvalue:.5f}, isolated {iso[j]:.5f}, {rel:.2e}")
    print("\n".join(lines))
    assert worst <= 0.01, "\n".join(lines)
    # the locked airframe feels no load: its rows do not see the load's states (to the differences' round-off)
    a = lm.abcd[0]
    n = lm.n_aircraft
    assert np.max(np.abs(a[:n, n:])) <= 1e-9 * np.max(np.abs(a[:n, :n]))


def test_coupled_model_names_states_and_modes(cfg):
    fdm, _res, load = fly_with_load(AIRSPEED_KT, cfg)
    lm = linearize_coupled(fdm, load, AIRSPEED_KT)
    sys = lm.sys
    assert list(sys.input_labels) == ["y_cmd_ft"]
    assert list(sys.state_labels[:len(AC_STATES) + len(AP_STATES)]) == list(AC_STATES + AP_STATES)
    assert "psi_rad" in sys.state_labels and "phi_rad" in sys.output_labels
    ms = lm.modes()
    owners = {m.owner for m in ms}
    assert owners == {"aircraft", "load"}
    assert len({m.name for m in ms}) == len(ms)
    # the coupled yaw-roll mode of the load is the one the ACH must stabilise: unstable open loop at 80 kt
    roll_yaw = [m for m in ms if m.owner == "load" and "roll-yaw" in m.name]
    assert len(roll_yaw) == 1 and roll_yaw[0].eigenvalue.real > 0
    # the reduced model for design has the neutral along/cross-track translation removed, nothing else
    ds = lm.design_sys
    assert ds.nstates == sys.nstates - 2
    full = np.sort_complex(np.linalg.eigvals(sys.A))
    red = np.sort_complex(np.linalg.eigvals(ds.A))
    zeros = np.argsort(np.abs(full))[:2]
    assert np.max(np.abs(full[zeros])) < 1e-5
    assert np.allclose(np.sort_complex(np.delete(full, zeros)), red, rtol=1e-4, atol=1e-5)
