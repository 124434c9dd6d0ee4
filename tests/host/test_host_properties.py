"""The property table and the structural-frame/sign conventions of hook forces (cf. JSBSim's TestExternalReactions)."""

import numpy as np
import pytest

from conex_jsb.host import aircraft
from conex_jsb.host.properties import Fdm, HookForce, PropertyError


@pytest.fixture(scope="module")
def fdm():
    f = Fdm.load()
    f.set("ic_h_sl_ft", 1000.0)
    f.run_ic()
    return f


def _external(fdm, hook, F_b):
    hook.set_force_b_lb(F_b)
    fdm.run_ic()
    return fdm.external_body_force_moment()


def test_generated_xml_is_committed():
    """The committed aircraft files are exactly what the preset generates (no hand edits, no stale values)."""
    d = aircraft.XML_PATH.parent
    assert (d / "ch47.xml").read_text() == aircraft.generate()
    assert (d / "systems" / "ch47_controls.xml").read_text() == aircraft.generate_controls()
    assert (d / "systems" / "ch47_autopilot.xml").read_text() == aircraft.generate_autopilot()


@pytest.mark.parametrize("name", ["hook_fwd", "hook_aft"])
def test_hook_force_gives_r_cross_f(fdm, name):
    hook = HookForce(fdm, name)
    F0, M0 = _external(fdm, hook, [0.0, 0.0, 0.0])  # the rotors' share of the external forces
    F_b = np.array([300.0, -200.0, 2500.0])
    F1, M1 = _external(fdm, hook, F_b)
    hook.set_force_b_lb([0.0, 0.0, 0.0])
    # hook position from the preset: body axes (x fwd, y right, z down) from the c.g.
    geo = aircraft.geometry()
    r_b = np.array(geo.body_ft(geo.fwd_hook_in if name == "hook_fwd" else geo.aft_hook_in))
    np.testing.assert_allclose(F1 - F0, F_b, atol=1e-6)
    np.testing.assert_allclose(M1 - M0, np.cross(r_b, F_b), atol=1e-6)
    # signs pinned independently of the cross product: the mostly downward pull ahead of the c.g.
    # (forward hook) pitches the nose down (M < 0), behind it (rear hook) nose up
    assert np.sign((M1 - M0)[1]) == (-1.0 if name == "hook_fwd" else 1.0)


def test_hook_lateral_location_moves_at_run_time(fdm):
    hook = HookForce(fdm, "hook_fwd")
    y0 = hook.location_struct_in()[1]
    F_b = np.array([0.0, 0.0, 1000.0])
    _, M_a = _external(fdm, hook, F_b)
    hook.set_location_y_in(y0 + 24.0)      # 2 ft to the right
    _, M_b = _external(fdm, hook, F_b)
    hook.set_location_y_in(y0)
    hook.set_force_b_lb([0.0, 0.0, 0.0])
    # a downward 1000 lb pull 2 ft right of the previous point: roll moment y*Fz = +2000 lb ft (right wing down)
    np.testing.assert_allclose(M_b - M_a, [2.0 * 1000.0, 0.0, 0.0], atol=1e-6)


def test_missing_property_is_named(fdm):
    with pytest.raises(PropertyError, match="external_reactions/no_such_hook/magnitude"):
        HookForce(fdm, "no_such_hook")
    with pytest.raises(PropertyError, match="unknown"):
        fdm.set("not_a_logical_name", 1.0)
    with pytest.raises(PropertyError, match="not finite"):
        fdm.set("trim_collective_deg", float("nan"))
    with pytest.raises(PropertyError, match="dt_s"):
        Fdm.load(dt_s=0.5)
