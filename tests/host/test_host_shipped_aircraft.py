"""The plugin on an aircraft shipped inside the jsbsim package (the 737): hooks added by a wrapper folder,
the package left untouched, JSBSim applying exactly the load's hook forces, a short flight with the load."""

import hashlib
import math

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.host.properties import PropertyError
from conex_jsb.host.shipped import default_hooks_struct_in, package_root, trimmed_with_load, write_wrapper

AIRCRAFT = "737"


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    shipped = package_root() / "aircraft" / AIRCRAFT / f"{AIRCRAFT}.xml"
    before = _digest(shipped)
    fdm, load = trimmed_with_load(AIRCRAFT, tmp_path_factory.mktemp("wrap"), 140.0, 5000.0,
                                  load_config("conex-4k"))
    return fdm, load, before, shipped


def test_package_untouched_and_wrapper_declares_hooks(flown, tmp_path):
    fdm, load, before, shipped = flown
    assert _digest(shipped) == before
    d = write_wrapper(AIRCRAFT, tmp_path, default_hooks_struct_in(AIRCRAFT))
    assert 'name="hook_fwd"' in (d / f"{AIRCRAFT}.xml").read_text()
    with pytest.raises(PropertyError, match="not shipped"):
        write_wrapper("no-such-aircraft", tmp_path, {})


def test_jsbsim_applies_the_load_hook_forces(flown):
    fdm, load, *_ = flown
    a = fdm.airframe_state()   # the body axes the step rotates the hook forces into
    load.step()
    fdm.run()             # JSBSim's force sum reports the body forces just written
    F_ext, M_ext = fdm.external_body_force_moment()
    F_b = [a.R_eb.T @ f for f in load.last_hook_force_e_lb]
    np.testing.assert_allclose(F_ext, F_b[0] + F_b[1], rtol=1e-9, atol=1e-6)
    r_b = [h.position_b_ft(a.cg_struct_in) for h in load.hooks]
    M_b = np.cross(r_b[0], F_b[0]) + np.cross(r_b[1], F_b[1])
    np.testing.assert_allclose(M_ext, M_b, rtol=1e-6, atol=1e-2)   # c.g. moves with fuel burn
    assert np.linalg.norm(F_ext) > 0.9 * load.model.params.mass_slug * 32.174   # about the load's weight or more


def test_short_flight_with_the_load(flown):
    fdm, load, *_ = flown
    v0 = fdm.get("vtrue_kt")
    for _ in range(int(3.0 / fdm.dt_s)):
        load.step()
        fdm.run()
    o = load.outputs()
    assert np.isfinite(load.x).all()
    assert abs(fdm.get("vtrue_kt") - v0) < 2.0 and abs(fdm.get("h_sl_ft") - 5000.0) < 20.0
    assert math.degrees(o["theta_fwd_rad"]) > 20.0           # the load trails aft of the hooks at 140 kt
    assert 0.5 < o["tau_fwd_g"] + o["tau_rear_g"] < 5.0
