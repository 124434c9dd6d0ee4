"""Inputs in flight (conex_jsb.host.flight_inputs) on the real JSBSim host: a forward-hook frequency sweep (the
tunnel's Tischler sweep, through the hook's actuator) is an identification experiment in flight, and a pilot
doublet on top of the autopilot moves the aircraft; the record carries the command that drove the hook."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.errors import ConfigError
from conex_jsb.host.flight_inputs import flight_inputs
from conex_jsb.runfile import read_run

AIRSPEED_KT = 60.0
SWEEP = {"inputs.start_s": 1.0, "inputs.amplitude_ft": 0.5, "inputs.sweep_omega_start_rad_s": 0.3,
         "inputs.sweep_omega_end_rad_s": 4.0, "inputs.sweep_duration_s": 40.0}
FLIGHT_S = 42.0


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    from conex_jsb.host.flight_job import fly, prepare_flight
    cfg = load_config("conex-2k", overrides=SWEEP)
    loop = prepare_flight(AIRSPEED_KT, cfg, inputs=flight_inputs(cfg, "sweep"))
    return read_run(fly(AIRSPEED_KT, FLIGHT_S, tmp_path_factory.mktemp("sweep") / "sweep.csv", cfg, loop=loop))


def test_a_hook_sweep_in_flight_identifies_the_lateral_pendulum(swept):
    """phi / Y_cmd from the recorded command and roll (composite-window CIFER-style estimate): coherent
    (g^2 >= 0.6, CIFER's threshold) at the load's lateral pendulum (the linear model's, 60 kt), where the
    response stands out of the band around it (the first point, 0.6 rad/s, is below what the windows resolve)."""
    from conex_jsb.analysis.freqresp import COHERENCE_MIN, frequency_response
    from conex_jsb.analysis.modes import modes
    from conex_jsb.load.linearize import linearize
    (pendulum,) = [m.frequency_rad_s for m in modes(linearize(swept_cfg(), AIRSPEED_KT)) if m.name == "lateral pendulum"]
    t, ch = swept.t_s, swept.channels
    assert np.max(np.abs(ch["y_cmd"])) == pytest.approx(0.5, rel=1e-3)
    assert swept.sidecar["run"]["inputs"] == {"hook": "sweep", "pilot": "none"}
    band = (t >= 1.0) & (t <= 41.0)
    omega = np.linspace(0.6, 3.0, 25)
    fr = frequency_response(t[band], ch["y_cmd"][band], ch["phi"][band], omega)
    at = int(np.argmin(np.abs(omega - pendulum)))
    print(f"\nlateral pendulum {pendulum:.3f} rad/s: coherence {np.round(fr.coherence, 2)}")
    assert fr.coherence[at] >= COHERENCE_MIN, (pendulum, fr.coherence[at])
    gain = np.abs(fr.h)
    assert gain[at] > 2.0 * max(gain[1], gain[-1]), gain      # a resonance there: twice the band's ends


def swept_cfg():
    return load_config("conex-2k", overrides=SWEEP)


def test_a_pilot_doublet_rides_on_the_autopilot(tmp_path):
    """A lateral-cyclic doublet on top of the autopilot rolls the aircraft one way, then the other, and the
    autopilot brings it back; the record carries the pilot's input."""
    from conex_jsb.host.flight_job import fly, prepare_flight
    cfg = load_config("conex-2k", overrides={"inputs.start_s": 0.5, "inputs.doublet_width_s": 1.0})
    loop = prepare_flight(AIRSPEED_KT, cfg, inputs=flight_inputs(cfg, pilot="lateral:doublet"))
    run = read_run(fly(AIRSPEED_KT, 4.0, tmp_path / "doublet.csv", cfg, loop=loop))
    t, pilot, roll = run.t_s, run.extra["pilot_lat_cyclic"], run.channels["ac_phi"]
    amp = np.deg2rad(cfg.section("pilot_inputs")["amplitude_deg"])
    assert np.max(pilot) == pytest.approx(amp) and np.min(pilot) == pytest.approx(-amp)
    assert np.max(np.abs(roll[t <= 0.5])) < np.deg2rad(1e-6)          # trimmed until the input starts
    # the roll rate follows the doublet: one sign over its first half, the other over its second
    rate = run.channels["ac_p"]
    first, second = rate[(t > 0.6) & (t <= 1.5)], rate[(t > 1.6) & (t <= 2.5)]
    print(f"\nroll rate over the doublet's halves: {np.mean(first):.4g}, {np.mean(second):.4g} rad/s")
    assert np.mean(first) * np.mean(second) < 0.0 and min(abs(np.mean(first)), abs(np.mean(second))) > 1e-3


@pytest.mark.parametrize("over, kind, words", [
    ({"inputs.amplitude_ft": 4.0}, "doublet", ("travel", "4 ft", "travel_limit_ft = 3 ft")),
    ({"inputs.sweep_omega_end_rad_s": 12.0}, "sweep", ("0.5 ft at 12 rad/s", "6 ft/s", "rate_limit_ft_s = 3 ft/s"))])
def test_an_input_beyond_the_actuator_is_refused(over, kind, words):
    with pytest.raises(ConfigError) as err:
        flight_inputs(load_config("conex-2k", overrides=over), kind)
    for w in words:
        assert w in str(err.value)
