"""The flight job behind ``conex-jsb fly`` (and each flight of ``sweep``): the CH-47 host trimmed with the load,
flown, written as a measured-run file with its sidecar (docs/model.md)."""

from __future__ import annotations

from pathlib import Path

from ..schema import FLIGHT_AIRSPEED, FLIGHT_DURATION, check


FLY_RATE_HZ = 20.0           # the recording rate of ``fly``
LOAD_CG_COLUMNS = ("x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps")   # the load c.g. (E) and velocity (L)


class FlightDiverged(RuntimeError):
    """A flight left the sane state space; what was recorded is in ``path`` (sidecar ``status = "diverged"``)."""

    def __init__(self, t_s: float, reason: str, path: Path):
        self.t_s, self.reason, self.path = t_s, reason, path
        super().__init__(f"the flight diverged at t = {t_s:.2f} s ({reason}); what was recorded is in {path}")


def prepare_flight(airspeed_kt: float, cfg=None, controllers=None, n_sub: int = 1,
                   perturb: dict[str, float] | None = None, aircraft=None, flightgear: str | None = None,
                   origin: tuple[float, float] | None = None, inputs=None):
    """The CH-47 host trimmed at ``airspeed_kt`` with the load attached in its equilibrium plus ``perturb``
    (state name -> value, internal units), autopilot on, ``controllers`` (a ``ControllerSet`` or ``None``)
    in the loop: a ready ``FlightLoop``. ``aircraft``: an ``AircraftSpec`` (conex_jsb.host.flight) for another
    aircraft; ``flightgear``: ``HOST:PORT`` to stream JSBSim's native FlightGear packets to; ``origin``: the
    start's (latitude, longitude), deg; ``inputs``: the flight's test inputs
    (conex_jsb.host.flight_inputs.FlightInputs). Raises TrimError if the trim does not converge."""
    from conex_jsb.config import load_config
    from conex_jsb.host.flight import FlightLoop, fly_with_load

    check("--airspeed", airspeed_kt, FLIGHT_AIRSPEED)
    cfg = cfg or load_config()
    fdm, _, sl = fly_with_load(airspeed_kt, cfg=cfg, n_sub=n_sub, aircraft=aircraft, flightgear=flightgear,
                               origin=origin)
    sl.perturb(perturb or {})
    loop = FlightLoop(fdm, sl, cfg, controllers)
    loop.inputs = inputs
    return loop


def fly(airspeed_kt: float, duration_s: float, out: Path, cfg=None, controllers=None, n_sub: int = 1,
        perturb: dict[str, float] | None = None, telemetry=None, loop=None, progress=None) -> Path:
    """Fly the CH-47 host trimmed at ``airspeed_kt`` with the load attached (``prepare_flight``, or the
    prepared ``loop``) for ``duration_s``; write the measured run ``out`` (CSV at 20 Hz, docs/model.md's columns in
    the telemetry's names plus the aircraft's ``ac_*``, ``lat_deg``, ``lon_deg``, ``alt_ft``, the cable lengths
    ``L1_ft``..``L4_ft`` and the controllers' signals) and its sidecar through ``runfile.write_run``, and each
    row to ``telemetry`` (a telemetry Feeder) when given, the simulated time, s, to ``progress`` at each row.
    Returns ``out``. A flight that diverges still writes
    what it recorded (sidecar ``run.status = "diverged"``) and raises :class:`FlightDiverged`."""
    from conex_jsb import __version__
    from conex_jsb.host.air import AirSettings, still_columns
    from conex_jsb.host.flight import telemetry_row, telemetry_sample
    from conex_jsb.outfile import check_output
    from conex_jsb.runfile import aircraft_columns, write_run

    check("--duration", duration_s, FLIGHT_DURATION)
    out = check_output(out)
    if cfg is not None:
        AirSettings.from_config(cfg).check_flight(duration_s, "--gust")
    if loop is None:
        loop = prepare_flight(airspeed_kt, cfg, controllers, n_sub, perturb)
    fdm, sl, cfg = loop.fdm, loop.load, loop.cfg
    n = int(round(duration_s / fdm.dt_s))
    every = max(1, int(round(1.0 / FLY_RATE_HZ / fdm.dt_s)))
    rows: list[dict[str, float]] = []
    if telemetry is not None:
        loop.on_control_step = telemetry.control_step      # a paced flight answers a ground station's sets

    def record(k: int) -> None:
        if telemetry is not None:
            telemetry.pace(k * fdm.dt_s)                     # every step: FlightGear's packets too
        if k % every == 0:
            o = sl.outputs()
            sample = telemetry_sample(fdm, o, loop, sl)
            if telemetry is not None:
                telemetry.write(telemetry_row(fdm, o, loop, sl))       # paced with --realtime
            rows.append({**sample, **{n: o[n] for n in LOAD_CG_COLUMNS}, **aircraft_columns(sl.aircraft_state_e()),
                         **{f"L{i}_ft": float(v) for i, v in enumerate(sl.length_ft, start=1)}, **loop.signals(),
                         **(loop.air.columns(loop.t_s) if loop.air is not None else still_columns(fdm)),
                         **(loop.inputs.columns(loop.t_s) if loop.inputs is not None else {})})
            if progress is not None:
                progress(k * fdm.dt_s)

    stopped = loop.run(n, record)
    failure = None if stopped is None else (stopped.t_s, stopped.reason())
    columns = {name: [r.get(name, 0.0) for r in rows] for name in dict.fromkeys(k for r in rows for k in r)}
    name = fdm.exec.get_model_name() or "ch47"
    run = {"description": f"conex-jsb fly: {name} with the {cfg.load_name} load at {airspeed_kt:g} kt",
           "mode": "flight", "aircraft": name, "load": cfg.load_name, "scale": 1, "airspeed_kt": float(airspeed_kt),
           "duration_s": float(duration_s), "n_sub": int(sl.n_sub),
           "generator": f"conex-jsb {__version__}", "status": "ok" if failure is None else "diverged"}
    if perturb:
        run["perturb"] = dict(perturb)
    if loop.inputs is not None:
        run["inputs"] = loop.inputs.describe()
    if loop.stages:
        run["controllers"] = controllers.describe() if controllers else {}
    if failure is not None:
        run["t_fail_s"], run["fail_reason"] = failure
    stations = sl.hook_stations_b_ft()
    aircraft = {"hook_fwd_b_ft": [float(v) for v in stations[0]], "hook_rear_b_ft": [float(v) for v in stations[1]]}
    write_run(out, columns, {"run": run, "aircraft": aircraft, **cfg.to_dict()})
    if failure is not None:
        raise FlightDiverged(failure[0], failure[1], out)
    return out
