"""Cable laws: tension-only, damping only while taut, and a Bouc-Wen loop that dissipates energy."""

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.load.cables import CABLE_KINDS, cable_tension_one, table_tension_one
from conex_jsb.load.model import kernel_params

L0 = 16.0


@pytest.fixture(scope="module")
def cp():
    return kernel_params(load_config("conex-2k")).cable


@pytest.mark.parametrize("kind", list(CABLE_KINDS))
@pytest.mark.parametrize("d_ft", [0.0, 5.0, 15.99, 16.0])
@pytest.mark.parametrize("d_dot", [-50.0, 0.0, 50.0])
@pytest.mark.parametrize("z_bw", [-1.0, 0.0, 1.0])
def test_slack_cable_carries_exactly_zero(cp, kind, d_ft, d_dot, z_bw):
    t, _ = cable_tension_one(CABLE_KINDS[kind], d_ft, d_dot, L0, z_bw, cp)
    assert t == 0.0


@pytest.mark.parametrize("kind", list(CABLE_KINDS))
def test_tension_never_negative_while_taut(cp, kind):
    """A fast-shortening taut cable: the damping term would pull negative; the total is clipped to zero."""
    t, _ = cable_tension_one(CABLE_KINDS[kind], L0 * 1.005, -100.0, L0, 0.0, cp)
    assert t == 0.0
    t_slow, _ = cable_tension_one(CABLE_KINDS[kind], L0 * 1.03, -0.1, L0, 0.0, cp)
    assert t_slow > 0.0


def test_damping_acts_only_while_taut(cp):
    taut_fast, _ = cable_tension_one(CABLE_KINDS["table"], L0 * 1.03, 2.0, L0, 0.0, cp)
    taut_still, _ = cable_tension_one(CABLE_KINDS["table"], L0 * 1.03, 0.0, L0, 0.0, cp)
    assert taut_fast - taut_still == pytest.approx(cp.damping_lb_s_ft * 2.0)


def test_table_interpolates_and_extends_last_slope(cp):
    s, f = cp.table_strain, cp.table_tension_lb
    assert table_tension_one(s[3], s, f) == pytest.approx(f[3])
    assert table_tension_one(0.5 * (s[3] + s[4]), s, f) == pytest.approx(0.5 * (f[3] + f[4]))
    slope = (f[-1] - f[-2]) / (s[-1] - s[-2])
    assert table_tension_one(s[-1] + 0.02, s, f) == pytest.approx(f[-1] + slope * 0.02)


def _cycle_work(cp, kind, damping=0.0, n=20000, cycles=3):
    """Work done on the cable over strain cycles 3 % +- 1 % (ft lb): positive means dissipated."""
    cpd = cp._replace(damping_lb_s_ft=damping)
    period = 2.0
    t = np.linspace(0.0, cycles * period, cycles * n + 1)
    dt = t[1] - t[0]
    eps = 0.03 + 0.01 * np.sin(2 * np.pi * t / period)
    d = L0 * (1.0 + eps)
    d_dot = np.gradient(d, dt)
    z, tension = 0.0, np.empty_like(t)
    for i in range(len(t)):
        tension[i], z_dot = cable_tension_one(CABLE_KINDS[kind], d[i], d_dot[i], L0, z, cpd)
        z += z_dot * dt
    last = slice((cycles - 1) * n, cycles * n + 1)  # the settled last cycle
    return float(np.trapezoid(tension[last], d[last]))


def test_bouc_wen_cycle_dissipates_positive_energy(cp):
    w_hyst = _cycle_work(cp, "hysteretic")
    w_table = _cycle_work(cp, "table")
    assert w_hyst > 0.0
    assert abs(w_table) < 1e-6 * w_hyst  # the averaged curve alone is elastic: no loop
    # the loop's size follows the configured half-width: about 2 * hw * mean tension * stroke
    stroke_ft = 2 * 0.01 * L0
    mean_t = table_tension_one(0.03, cp.table_strain, cp.table_tension_lb)
    assert 0.3 < w_hyst / (2 * cp.half_width * mean_t * stroke_ft) < 1.5
