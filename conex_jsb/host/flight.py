"""Fly the host: trim, then hold the trim with the JSBSim autopilot (aircraft/ch47/systems/ch47_autopilot.xml)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from conex_jsb.sim.stages import Stages
from conex_jsb.host.aircraft import AIRCRAFT_NAME, HOOK_FORCE_NAMES
from conex_jsb.host.properties import PROPERTIES, TRIM_CONTROLS, Fdm
from conex_jsb.host.trim import TrimResult, trim
from conex_jsb.units import deg_to_rad, fps_to_kt, rad_to_deg


def engage_autopilot(fdm: Fdm, result: TrimResult, altitude_ft: float) -> None:
    """Hold the trimmed airspeed, the altitude and the heading about the trim attitude."""
    # the speed loop holds the forward (body-u) airspeed; hold the trimmed one (relative to the air: in wind the
    # velocity over the ground differs)
    fdm.set("ap_airspeed_kt", fps_to_kt(fdm.get("u_aero_b_fps")))
    fdm.set("ap_altitude_ft", altitude_ft)
    fdm.set("ap_heading_rad", deg_to_rad(result.heading_deg))
    fdm.set("ap_theta_trim_rad", deg_to_rad(result.theta_deg))
    fdm.set("ap_phi_trim_rad", deg_to_rad(result.phi_deg))
    # Evaluate the autopilot once (dt = 0, still disengaged) with the new setpoints: JSBSim's PID integrates
    # with Adams-Bashforth 2, so a stale previous input (e.g. an altitude error of -1000 ft from before the
    # setpoints were written) would kick the integrators on the first step (0.02 deg of collective).
    fdm.run_ic()
    fdm.set("ap_engage", 1.0)


def trimmed_fdm(airspeed_kt: float, altitude_ft: float = 1000.0, heading_deg: float = 0.0, autopilot: bool = True,
                dt_s: float = 1.0 / 120.0) -> tuple[Fdm, TrimResult]:
    """A CH-47 host trimmed in level flight without the load, autopilot engaged."""
    fdm = Fdm.load(dt_s=dt_s)
    res = trim(fdm, airspeed_kt, 0.0, heading_deg, altitude_ft)
    if autopilot:
        engage_autopilot(fdm, res, altitude_ft)
    return fdm, res


@dataclass(frozen=True)
class AircraftSpec:
    """Which JSBSim aircraft carries the load: ``name`` in ``directory`` (a folder holding NAME/NAME.xml;
    ``None``: this project's aircraft folder), the load hanging from the two BODY-frame
    ``<external_reactions>`` forces ``hooks`` (forward, rear)."""

    name: str = AIRCRAFT_NAME
    directory: Path | None = None
    hooks: tuple[str, str] = HOOK_FORCE_NAMES

    def load(self, dt_s: float = 1.0 / 120.0) -> Fdm:
        if self.directory is None:
            return Fdm.load(self.name, dt_s=dt_s)
        from conex_jsb.host.shipped import load_folder
        return load_folder(self.directory, self.name, self.hooks, dt_s)


def _has_rotor_trim(fdm: Fdm) -> bool:
    """The aircraft carries this project's CH-47 rotor controls (then the project's trim and autopilot fly it)."""
    return all(fdm.has(PROPERTIES[n][0]) for n in TRIM_CONTROLS)


def fly_with_load(airspeed_kt: float, cfg=None, altitude_ft: float = 1000.0, heading_deg: float = 0.0,
                  n_sub: int = 4, iterations: int = 3, dt_s: float = 1.0 / 120.0, autopilot: bool = True,
                  lock_airframe: bool = False, aircraft: AircraftSpec | None = None, flightgear: str | None = None,
                  origin: tuple[float, float] | None = None):
    """Trim the host with the load hanging in its steady equilibrium (fixed-point iteration between the
    aircraft trim and the load's equilibrium under the trimmed hooks), attach it, engage the autopilot.
    ``lock_airframe``: the airframe feels the constant trim hook forces (held to its trimmed flight).
    ``aircraft``: another aircraft (default the project's CH-47). One with the CH-47's rotor controls is
    trimmed by the project's trim and flown on its autopilot; any other by JSBSim's own trim
    (conex_jsb.host.shipped.trim_with_load), flown by its own flight controls (``autopilot`` and
    ``lock_airframe`` apply to the CH-47 kind only); its TrimResult is then ``None``. ``flightgear``:
    ``HOST:PORT`` to stream JSBSim's native FlightGear packets to (conex_jsb.host.flightgear; set before the
    trim, whose ``run_ic`` opens JSBSim's outputs). ``origin``: (latitude, longitude) in deg where the flight
    starts (None: JSBSim's default, 0, 0).

    The steady wind of ``cfg``'s ``[air]`` (conex_jsb.host.air) is in the trim and the load's equilibrium.

    Returns (fdm, trim result, SlungLoad)."""
    from conex_jsb.host.air import AirSettings, set_steady_wind
    from conex_jsb.host.coupling import SlungLoad

    spec = aircraft or AircraftSpec()
    fdm = spec.load(dt_s)
    if origin is not None:
        fdm.set("ic_lat_geod_deg", float(origin[0]))
        fdm.set("ic_lon_deg", float(origin[1]))
    air = AirSettings.from_config(cfg) if cfg is not None else None
    if air is not None and air.wind_speed_kt > 0.0:
        set_steady_wind(fdm, air)
    if flightgear:
        from conex_jsb.host.flightgear import add_flightgear_output
        add_flightgear_output(fdm, flightgear)
        fdm.exec.disable_output()      # FlightGear sees the trimmed flight, not the trim's evaluations
    if not _has_rotor_trim(fdm):
        if air is not None and air.wind_speed_kt > 0.0:
            from conex_jsb.errors import ConfigError
            raise ConfigError(f"air.wind_speed_kt = {air.wind_speed_kt:g}: a steady wind is trimmed for aircraft with "
                              f"the CH-47's rotor controls only; allowed: 0 with aircraft '{spec.name}'")
        from conex_jsb.host.shipped import trim_with_load
        res, load = None, trim_with_load(fdm, spec.hooks, airspeed_kt, altitude_ft, cfg, n_sub=n_sub)
    else:
        F_e = None
        for i in range(iterations + 1):       # the last attach is the one flown
            res = trim(fdm, airspeed_kt, 0.0, heading_deg, altitude_ft, F_e, hooks=spec.hooks)
            load = SlungLoad.attach(fdm, hooks=spec.hooks, cfg=cfg, n_sub=n_sub,
                                    lock_airframe=lock_airframe and i == iterations,
                                    wind_e_fps=None if air is None else air.wind_ned_fps())   # E: NED here
            F_e = load.last_hook_force_e_lb
        if autopilot:
            engage_autopilot(fdm, res, altitude_ft)
    if flightgear:
        fdm.exec.enable_output()
    return fdm, res, load


class FlightLoop:
    """The coupled flight loop with the controllers (conex_jsb.control blocks) between load and aircraft.

    Each JSBSim step: the load's measured quantities now (plus ``t_s``) go to the controllers, stepped in order
    by the one closed-loop driver (conex_jsb.sim.stages.Stages, as in the tunnel): the hook stages' command
    (the ACH's) moves the forward hook, a rear-length stage (the cable-length controller) sets the rear cables'
    unstretched length; then ``load.step()`` and ``fdm.run()``. ``controllers`` is a
    ``conex_jsb.control.registry.ControllerSet`` or ``None`` (open loop). The air of ``cfg``
    (conex_jsb.host.air.FlightAir, ``None`` in still air) sets the load's wind before each step; ``inputs``
    (conex_jsb.host.flight_inputs.FlightInputs, or ``None``) add a test input to the forward hook's command and
    a pilot input to a rotor control."""

    def __init__(self, fdm: Fdm, load, cfg, controllers=None):
        from conex_jsb.host.air import flight_air
        self.fdm, self.load, self.cfg = fdm, load, cfg
        self.air = flight_air(fdm, load, cfg)
        self.inputs = None
        self.stages = controllers.stages(fdm.dt_s, cfg) if controllers else Stages()
        self.stages.rig(load.length_ft, cfg.rig.cable_length_ft)      # rigging offsets
        self.t_s = 0.0
        self.measurements: dict[str, float] = {}
        self.y_cmd_ft = 0.0
        #: called as ``on_control_step(t_s, parameters)`` before each control step (a ground station's
        #: parameter sets act there: telemetry Feeder.control_step); ``parameters`` names the blocks' settings
        self.on_control_step = None
        self.parameters = self.stages.parameters

    def signals(self) -> dict[str, float]:
        """The controllers' internal signals (unit-suffixed) after the last step."""
        return self.stages.signals()

    def step(self) -> None:
        dt = self.fdm.dt_s
        stages = self.stages
        if stages:
            if self.on_control_step is not None:
                self.on_control_step(self.t_s, self.parameters)
            m = self.load.outputs().as_dict()
            m["t_s"] = self.t_s
            self.measurements = m
            lengths = self.load.length_ft.copy() if stages.rear else None
            hook = stages.step(dt, m, lengths)
            if hook is not None:
                self.y_cmd_ft = hook
            if lengths is not None:
                self.load.length_ft = lengths
        commanded = bool(stages.hook)
        if self.inputs is not None:
            self.inputs.apply_pilot(self.fdm, self.t_s)
            y_in = self.inputs.hook_command_ft(self.t_s)
            if y_in is not None:
                self.y_cmd_ft = (self.y_cmd_ft if commanded else 0.0) + y_in
                commanded = True
        if self.air is not None:
            self.air.update(self.t_s)
        self.load.step(y_cmd_ft=self.y_cmd_ft if commanded else None)
        self.fdm.run()
        self.t_s += dt

    def run(self, n_steps: int, on_sample: Callable[[int], None] | None = None,
            progress: Callable[[float], None] | None = None, progress_every_s: float = 1.0) -> StepFailure | None:
        """The flight loop: ``n_steps`` steps, ``on_sample(k)`` at the state before step ``k`` (``k = n_steps``:
        the state after the last), ``progress(simulated_s)`` every ``progress_every_s`` of simulated time.
        Stops at the first step whose load diverges or whose JSBSim run fails, and returns it (``None`` if
        every step was flown). A gust that would not die out within the flight is a ConfigError."""
        if self.air is not None:
            self.air.air.check_flight(self.t_s + n_steps * self.fdm.dt_s)
        every = max(1, int(round(progress_every_s / self.fdm.dt_s)))
        for k in range(n_steps + 1):
            if on_sample is not None:
                on_sample(k)
            if k == n_steps:
                break
            try:
                self.step()
            except (FloatingPointError, RuntimeError) as err:
                return StepFailure(self.t_s, err)
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) * self.fdm.dt_s)
        return None


@dataclass(frozen=True)
class StepFailure:
    """The step a flight stopped at: the flight time it failed at (s) and why (the load diverged:
    FloatingPointError; JSBSim failed: RuntimeError)."""

    t_s: float
    error: Exception

    def reason(self) -> str:
        """The error in one line of at most 300 characters."""
        return " ".join(str(self.error).split())[:300]


def telemetry_sample(fdm, o, loop, sl) -> dict[str, float]:
    """One recorded flight row in the telemetry's names (docs/model.md load columns + ``ac_*`` aircraft state)."""
    d = rad_to_deg
    sample = {"t_s": fdm.get("sim_time_s"), "airspeed_kt": fdm.get("vtrue_kt"),
              "phi_deg": d(o["phi_rad"]), "theta_deg": d(o["theta_rad"]), "psi_deg": d(o["psi_rad"]),
              "p_dps": d(o["p_radps"]), "q_dps": d(o["q_radps"]), "r_dps": d(o["r_radps"]),
              "tau_fwd_g": o["tau_fwd_g"], "tau_rear_g": o["tau_rear_g"],
              "theta_fwd_deg": d(o["theta_fwd_rad"]), "phi_fwd_deg": d(o["phi_fwd_rad"]),
              "theta_rear_deg": d(o["theta_rear_rad"]), "phi_rear_deg": d(o["phi_rear_rad"]),
              "y_cmd_ft": loop.y_cmd_ft, "y_hook_fwd_ft": o["y_hook_fwd_ft"],
              "lat_deg": d(fdm.get("lat_geod_rad")), "lon_deg": d(fdm.get("lon_rad")), "alt_ft": fdm.get("h_sl_ft"),
              "ac_phi_deg": d(fdm.get("phi_rad")), "ac_theta_deg": d(fdm.get("theta_rad")),
              "ac_psi_deg": d(math.remainder(fdm.get("psi_rad"), 2.0 * math.pi)),
              "ac_airspeed_kt": fdm.get("vtrue_kt"), "ac_vs_fps": -fdm.get("v_down_fps"),
              "ac_vn_fps": fdm.get("v_north_fps"), "ac_ve_fps": fdm.get("v_east_fps")}
    for i, t in enumerate(o.tension_lb, start=1):
        sample[f"T{i}_lb"] = float(t)
    return sample


def telemetry_row(fdm, o, loop, sl) -> dict[str, float]:
    """A flight row for the telemetry: :func:`telemetry_sample` plus what the sinks carry beyond the CSV's
    sample: the load's c.g. (E, ft) and velocity (L, ft/s), the aircraft's c.g. (E, ft), both hooks where
    they are (E, ft; the forward one with its ACH offset along the lateral axis), so that the scene moves with
    the flight, and the controllers' signals and on flags (control/signals.py)."""
    hs = sl.hook_state()
    fwd = hs.r_e_ft[0] + hs.lat_axis_e * o["y_hook_fwd_ft"]
    ac = sl.aircraft_state_e()
    row = telemetry_sample(fdm, o, loop, sl)
    row.update({k: o[k] for k in ("x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps")})
    row.update({f"ac_{a}_ft": ac[f"ac_{a}"] for a in "xyz"})
    row.update({f"hook_{h}_{a}_ft": float(p[i]) for h, p in (("fwd", fwd), ("rear", hs.r_e_ft[1]))
                for i, a in enumerate("xyz")})
    row.update(loop.signals())
    row.update(loop.stages.switches())
    return row
