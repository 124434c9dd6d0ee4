"""Closed-form truth for the rigid body: NASA NESC Atmos_02 (tumbling brick) through the real integrator."""

import csv

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.load.model import IX, N_STATES
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from helpers import DATA_DIR, assert_channels_close

BRICK_MASS_SLUG = 0.155404754
BRICK_INERTIA = [0.001894220, 0.006211019, 0.007194665]


def _nesc_rates():
    with (DATA_DIR / "nesc_atmos_02" / "Atmos_02_sim_01.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    rates = {ax: np.array([float(r[f"bodyAngularRateWrtEi_deg_s_{name}"]) for r in rows])
             for ax, name in (("p", "Roll"), ("q", "Pitch"), ("r", "Yaw"))}
    return t, rates


def test_nesc_tumbling_brick_body_rates():
    """The brick of NESC Atmos_02 in our integrator (cables slack, aero off) keeps NESC's body rates to 1e-3 deg/s."""
    g = 32.174
    cfg = load_config("conex-2k", overrides={
        "load.weight_lb": BRICK_MASS_SLUG * g, "load.inertia_slug_ft2": BRICK_INERTIA,
        "environment.g_ft_s2": g, "rig.cable_length_ft": 1.0e5, "aero.enabled": False,
        "sim.max_distance_ft": 1e7, "sim.max_speed_fps": 1e5, "sim.sample_rate_hz": 10.0})
    x0 = np.zeros(N_STATES)
    x0[IX["z_ft"]] = 10.0
    x0[[IX["p_radps"], IX["q_radps"], IX["r_radps"]]] = np.radians([10.0, 20.0, 30.0])
    t_ref, rates = _nesc_rates()
    run = simulate_tunnel(cfg, AirspeedSchedule(0.0), 30.0, x0=x0)
    assert np.allclose(run.t_s, t_ref[: len(run.t_s)])
    assert len(run.t_s) == len(t_ref) == 301
    actual = {ax: np.degrees(run.state(f"{ax}_radps")) for ax in "pqr"}
    assert_channels_close(actual, rates, atol=1e-3, what="NESC Atmos_02 body rates [deg/s]")
    # the rates really move (a frozen integrator would fail above only if NESC were constant)
    assert np.ptp(rates["p"]) > 5.0
