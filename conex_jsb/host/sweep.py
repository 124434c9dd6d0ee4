"""The full-aircraft speed sweep: at each airspeed, trim the CH-47 host with the CONEX hanging in its
equilibrium, give the load a small yaw perturbation, fly ``duration_s`` on the autopilot (open loop, or with
the controllers in the loop), and measure over the last ``window_s``:

- aircraft trim attitude and controls;
- hook forces (mean, forward maximum, rear minimum) in g, cable tensions;
- LCO amplitudes (half peak-to-peak) of the load's psi, phi, theta and the roll-yaw frequency;
- rear-cable slack: the fraction of the window with cable 1 or 2 slack, and its minimum tension;
- hook usage: the ACH's largest and rms forward-hook displacement;
- the airframe's own motion (roll, yaw, altitude amplitudes).

The rear-cable slack speed is the first sweep speed at which a rear cable goes slack during the window; the
report also gives the bracket (the sweep speed before it, without slack).

No I/O here except :func:`write_report` (JSON, CSV, PNG). Used by ``conex-jsb sweep``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from conex_jsb.config import Config
from conex_jsb.errors import TrimError
from conex_jsb.analysis.lco import half_peak_to_peak as amplitude
from conex_jsb.analysis.plots import pyplot
from conex_jsb.host.regression import dominant_frequency_radps
from conex_jsb.outfile import check_output, json_safe
from conex_jsb.runfile import atomic_write
from conex_jsb.schema import FLIGHT_AIRSPEED, FLIGHT_DURATION, Field, Range, check
from conex_jsb.load.model import IX, OUTPUT_NAMES
from conex_jsb.sim.integrate import tumble_verdict, yawed_beyond
from conex_jsb.units import deg_to_rad, fps_to_kt, rad_to_deg

SLACK_TENSION_LB = 1e-6      # choice: a cable carrying less than this is slack (tension-only cables give exactly 0)


@dataclass
class SpeedResult:
    airspeed_kt: float
    mode: str                            # "open loop" or the controllers' names
    theta_trim_deg: float
    phi_trim_deg: float
    controls_deg: dict[str, float]
    long_cyclic_deg: float
    tau_fwd_mean_g: float
    tau_rear_mean_g: float
    tau_fwd_max_g: float
    tau_rear_min_g: float
    theta_fwd_mean_deg: float
    theta_rear_mean_deg: float
    psi_amp_deg: float
    phi_amp_deg: float
    theta_amp_deg: float
    lco_frequency_radps: float
    rear_min_tension_lb: float
    rear_slack_fraction: float
    hook_max_ft: float
    hook_rms_ft: float
    aircraft_phi_amp_deg: float
    aircraft_psi_amp_deg: float
    aircraft_h_amp_ft: float
    status: str = "ok"                   # "ok", or why there is no amplitude: "no trim", "diverged", "tumbled"
    reason: str = ""                     # a failed speed: what went wrong, one line

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def report_row(self) -> dict:
        """The row as reported: every measured value of a speed flown; only the speed, the mode, the status
        and the reason of a failed one (its numbers are not results)."""
        if not self.ok:
            return {"airspeed_kt": self.airspeed_kt, "mode": self.mode, "status": self.status, "reason": self.reason}
        d = asdict(self)
        d.pop("reason")
        return d

    @classmethod
    def from_row(cls, row: dict) -> "SpeedResult":
        """The result a report row (:meth:`report_row`, read back from a sweep's JSON report) was made of."""
        if row.get("status", "ok") != "ok":
            return _failed(row["airspeed_kt"], row["mode"], row["status"], row.get("reason", ""))
        return cls(**{k: float("nan") if v is None else v for k, v in row.items()})   # JSON holds no NaN

    def flat(self) -> dict:
        d = self.report_row()
        for k, v in d.pop("controls_deg", {}).items():
            d[k.removeprefix("trim_")] = v
        return d


REC_NAMES = ("tau_fwd_g", "tau_rear_g", "theta_fwd_rad", "theta_rear_rad", "psi_rad", "phi_rad", "theta_rad",
             "T1_lb", "T2_lb", "y_hook_fwd_ft")


def measuring_window_s(duration_s: float, window_s: float | None = None) -> float:
    """The last ``window_s`` seconds of a flight, where its statistics are taken (default: the last third, at
    least 2 s, at most the flight), s."""
    return min(duration_s, window_s if window_s is not None else max(duration_s / 3.0, min(duration_s, 2.0)))


def late_controllers(controllers, duration_s: float, window_s: float | None = None) -> list[str]:
    """One sentence for each controller of ``controllers`` that is still off when a flight of ``duration_s``
    starts its measuring window: its rows would measure the open loop, or a mix, under its name."""
    if not controllers:
        return []
    start_s = duration_s - measuring_window_s(duration_s, window_s)
    out = []
    for spec, st in controllers.items():
        name = f"the {spec.label}"
        on_s = getattr(st, "on_s", getattr(getattr(st, "base", None), "on_s", None))
        if on_s is not None and on_s > start_s:
            out.append(f"{name} switches on at {on_s:g} s, after the measuring window starts at {start_s:g} s "
                       f"of a {duration_s:g} s flight: its '{_mode(controllers)}' rows measure "
                       + ("the open loop" if on_s >= duration_s else "a mix of open and closed loop"))
    return out


def _mode(controllers) -> str:
    """The mode's name in the report: "open loop", "ACH", "cable length" or "ACH + cable length"."""
    return "open loop" if not controllers else " + ".join(spec.mode for spec, _ in controllers.items())


def _failed(airspeed_kt: float, mode: str, status: str, reason: str) -> SpeedResult:
    """A speed without a result (``status`` "no trim" or "diverged") or whose load tumbled (``status``
    "tumbled": the reason says when); its numbers are NaN and never reported."""
    nan = float("nan")
    return SpeedResult(float(airspeed_kt), mode, *([nan] * 2), {}, *([nan] * 18), status=status,
                       reason=" ".join(str(reason).split())[:300])


class _TumbleWatch:
    """Whether the load tumbled in a flight: its yaw relative to the aircraft's heading, upright, more than
    ``tumble_yaw_deg`` from the trim's (the tunnel's criterion, :func:`conex_jsb.sim.integrate.yawed_beyond`, in
    the aircraft's heading: a turn is no tumble). ``t_s``: the first flight time it did, or None."""

    def __init__(self, fdm, sl, tumble_yaw_deg: float):
        self.fdm, self.sl, self.limit_rad = fdm, sl, float(deg_to_rad(tumble_yaw_deg))
        self.t_s: float | None = None
        self.rel0 = self._relative_yaw()

    def _relative_yaw(self) -> float:
        d = self.sl.x[IX["psi_rad"]] - self.fdm.get("psi_rad")
        return math.remainder(d, 2.0 * math.pi)       # wrapped to [-pi, pi]: the aircraft's heading is wrapped

    def check(self, t_s: float) -> None:
        if self.t_s is None:
            rel = self.rel0 + math.remainder(self._relative_yaw() - self.rel0, 2.0 * math.pi)
            if yawed_beyond(rel, self.sl.x[IX["theta_rad"]], self.sl.x[IX["phi_rad"]], self.rel0, self.limit_rad):
                self.t_s = t_s


class _Recorder:
    """The load's and the airframe's measured quantities over a window, then the sweep row's statistics."""

    def __init__(self, n: int):
        self.idx = [OUTPUT_NAMES.index(c) for c in REC_NAMES]
        self.rec = np.full((n, len(REC_NAMES)), np.nan)
        self.ac = np.full((n, 3), np.nan)
        self.j = 0

    def add(self, fdm, sl) -> None:
        if self.j < len(self.rec):
            self.rec[self.j] = sl.outputs().values[self.idx]
            self.ac[self.j] = (fdm.get("phi_rad"), fdm.get("psi_rad"), fdm.get("h_sl_ft"))
            self.j += 1

    def result(self, airspeed_kt: float, mode: str, trim, dt_s: float, status: str) -> SpeedResult:
        ok = ~np.isnan(self.rec[:, 0])
        r = {c: self.rec[ok, i] for i, c in enumerate(REC_NAMES)}
        t = np.arange(len(self.rec))[ok] * dt_s
        ac = self.ac[ok]
        if ok.sum() < 2:
            r = {c: np.array([np.nan, np.nan]) for c in REC_NAMES}
            t, ac = np.array([0.0, dt_s]), np.full((2, 3), np.nan)
        rear_min = np.minimum(r["T1_lb"], r["T2_lb"])
        deg = rad_to_deg
        return SpeedResult(
            airspeed_kt=float(airspeed_kt), mode=mode, theta_trim_deg=trim.theta_deg, phi_trim_deg=trim.phi_deg,
            controls_deg=dict(trim.controls_deg), long_cyclic_deg=trim.long_cyclic_deg,
            tau_fwd_mean_g=float(np.mean(r["tau_fwd_g"])), tau_rear_mean_g=float(np.mean(r["tau_rear_g"])),
            tau_fwd_max_g=float(np.max(r["tau_fwd_g"])), tau_rear_min_g=float(np.min(r["tau_rear_g"])),
            theta_fwd_mean_deg=deg(float(np.mean(r["theta_fwd_rad"]))),
            theta_rear_mean_deg=deg(float(np.mean(r["theta_rear_rad"]))),
            psi_amp_deg=deg(amplitude(r["psi_rad"])), phi_amp_deg=deg(amplitude(r["phi_rad"])),
            theta_amp_deg=deg(amplitude(r["theta_rad"])),
            lco_frequency_radps=dominant_frequency_radps(t, r["psi_rad"]),
            rear_min_tension_lb=float(np.min(rear_min)),
            rear_slack_fraction=float(np.mean(rear_min <= SLACK_TENSION_LB)),
            hook_max_ft=float(np.max(np.abs(r["y_hook_fwd_ft"]))),
            hook_rms_ft=float(np.sqrt(np.mean(r["y_hook_fwd_ft"] ** 2))),
            aircraft_phi_amp_deg=deg(amplitude(ac[:, 0])), aircraft_psi_amp_deg=deg(amplitude(np.unwrap(ac[:, 1]))),
            aircraft_h_amp_ft=amplitude(ac[:, 2]), status=status)


RAMP_RATE = Field("number", range=Range(0.01, 10.0), note="kt/s")   # the autopilot lags ~1 kt per 0.1 kt/s (fly_ramp)
RAMP_BIN = Field("number", range=Range(1.0, 50.0), note="kt")       # the ramp's speed bins (fly_ramp)


def _check(airspeed_kt: float, duration_s: float) -> None:
    check("airspeed_kt", airspeed_kt, FLIGHT_AIRSPEED)
    check("duration_s", duration_s, FLIGHT_DURATION)


def fly_one(airspeed_kt: float, duration_s: float, cfg: Config, controllers=None, window_s: float | None = None,
            perturb_psi_deg: float = 2.0, n_sub: int = 1,
            progress: Callable[[float], None] | None = None, telemetry=None,
            origin: tuple[float, float] | None = None) -> SpeedResult:
    """One trimmed coupled flight at ``airspeed_kt``; ``progress(simulated_s)`` about once a simulated second.
    Rows at 20 Hz go to ``telemetry``'s ``write`` if given (paced when the Feeder is, as with ``--realtime``): a
    Feeder, or a function returning the context manager of one (opened only once the trim succeeded, so a speed
    that cannot trim leaves no log). A trim that does not converge or a flight that diverges gives a failed row
    (``status`` "no trim" / "diverged" with the ``reason``), not numbers; so does a load that tumbles (``status``
    "tumbled", the reason its time: :class:`_TumbleWatch`). ``origin``: the start's (latitude, longitude), deg
    (fly_with_load)."""
    from conex_jsb.host.flight import FlightLoop, fly_with_load, telemetry_row

    _check(airspeed_kt, duration_s)
    window_s = measuring_window_s(duration_s, window_s)
    mode = _mode(controllers)
    try:
        fdm, res, sl = fly_with_load(airspeed_kt, cfg=cfg, n_sub=n_sub, origin=origin)
    except TrimError as err:      # e.g. the collective on its limit: the load is too heavy or its drag too large
        return _failed(airspeed_kt, mode, "no trim", err)
    watch = _TumbleWatch(fdm, sl, cfg.sim.tumble_yaw_deg)      # the trim's relative yaw, before the perturbation
    sl.perturb({"psi_rad": deg_to_rad(perturb_psi_deg)})
    loop = FlightLoop(fdm, sl, cfg, controllers)
    n = int(round(duration_s / fdm.dt_s))
    n_win = max(2, int(round(window_s / fdm.dt_s)))
    rec = _Recorder(n_win)
    tel_every = max(1, int(round(0.05 / fdm.dt_s)))
    with telemetry() if callable(telemetry) else contextlib.nullcontext(telemetry) as tel:
        if tel is not None:
            loop.on_control_step = getattr(tel, "control_step", None)   # paced: a ground station's sets act

        def sample(k: int) -> None:          # after step k - 1
            if k > 0 and tel is not None and (k - 1) % tel_every == 0:
                tel.write(telemetry_row(fdm, sl.outputs(), loop, sl))      # paced with --realtime
            if k > 0 and k - 1 >= n - n_win:
                rec.add(fdm, sl)
            if k > 0:
                watch.check(k * fdm.dt_s)

        stopped = loop.run(n, sample, progress)
        if stopped is not None:
            return _failed(airspeed_kt, mode, "diverged", f"diverged at t = {stopped.t_s:.2f} s: {stopped.error}")
    if watch.t_s is not None:                 # a tumble is a result, never an amplitude: the row says when
        return _failed(airspeed_kt, mode, "tumbled", tumble_verdict(watch.t_s))
    return rec.result(airspeed_kt, mode, res, fdm.dt_s, "ok")


def fly_ramp(start_kt: float, end_kt: float, rate_kt_per_s: float, cfg: Config, controllers=None,
             bin_kt: float = 10.0, perturb_psi_deg: float = 2.0, n_sub: int = 1,
             progress: Callable[[float], None] | None = None,
             origin: tuple[float, float] | None = None) -> list[SpeedResult]:
    """One continuous flight with the airspeed ramped slowly from ``start_kt`` to ``end_kt``.

    The aircraft is trimmed with the load at the bin centres (every ``bin_kt``); in flight the autopilot's
    speed setpoint moves at ``rate_kt_per_s`` and the trim controls, trim attitude and body-u setpoint are
    fed forward, interpolated in the trim table at the commanded speed. One row per bin: the statistics of
    the load and the airframe while the airspeed flown is within half a bin of its centre (the autopilot lags
    the setpoint by about 1 kt per 0.1 kt/s of ramp rate). From the bin in which the load tumbles
    (:class:`_TumbleWatch`) on, each bin's row is "tumbled" with the time and the airspeed flown. ``origin``: the
    start's (latitude, longitude), deg."""
    from conex_jsb.host.flight import FlightLoop, fly_with_load
    from conex_jsb.host.properties import TRIM_CONTROLS

    check("rate_kt_per_s", rate_kt_per_s, RAMP_RATE)
    check("bin_kt", bin_kt, RAMP_BIN)
    duration_s = abs(end_kt - start_kt) / rate_kt_per_s
    _check(start_kt, duration_s)
    _check(end_kt, duration_s)
    mode = _mode(controllers) + " (ramp)"
    sign = 1.0 if end_kt >= start_kt else -1.0
    centres = list(np.arange(start_kt, end_kt + sign * 1e-9, sign * bin_kt))
    table = []                                       # (kt, trim result, body-u kt) at each trimmable centre
    rows: dict[float, SpeedResult] = {}
    for v in centres:
        try:
            f, res, _ = fly_with_load(float(v), cfg=cfg, n_sub=n_sub, autopilot=False, origin=origin)
            table.append((float(v), res, fps_to_kt(f.get("u_b_fps"))))
        except TrimError as err:
            rows[float(v)] = _failed(v, mode, "no trim", err)
    if len(table) < 2:
        raise TrimError(f"the ramp {start_kt:g} -> {end_kt:g} kt has fewer than two trimmable speeds"
                        + "".join(f"; {r.airspeed_kt:g} kt: {r.reason}" for r in list(rows.values())[:1]))
    kt = np.array([t[0] for t in table]) * sign
    feed = {name: np.array([t[1].controls_deg[name] for t in table]) for name in TRIM_CONTROLS}
    feed["ap_theta_trim_rad"] = deg_to_rad([t[1].theta_deg for t in table])
    feed["ap_phi_trim_rad"] = deg_to_rad([t[1].phi_deg for t in table])
    feed["ap_airspeed_kt"] = np.array([t[2] for t in table])
    v_last = table[-1][0]
    fdm, res0, sl = fly_with_load(table[0][0], cfg=cfg, n_sub=n_sub, origin=origin)
    watch = _TumbleWatch(fdm, sl, cfg.sim.tumble_yaw_deg)
    sl.perturb({"psi_rad": deg_to_rad(perturb_psi_deg)})
    loop = FlightLoop(fdm, sl, cfg, controllers)
    settle_s = 10.0                                 # choice: hold the end speed so the last bin is flown
    n = int(round((abs(v_last - table[0][0]) / rate_kt_per_s + settle_s) / fdm.dt_s))
    per_bin = 2 * int(round(bin_kt / rate_kt_per_s / fdm.dt_s)) + 2   # room for a lagging, slower pass
    recs = {t[0]: _Recorder(per_bin) for t in table}
    v_cmd = table[0][0]
    tumbled_at: list = []                          # (bin centre, airspeed flown kt) when the load tumbled

    def feed_forward(k: int) -> None:             # the ramp's set-points, then the bin's record
        nonlocal v_cmd
        v_cmd = table[0][0] + sign * min(rate_kt_per_s * k * fdm.dt_s, abs(v_last - table[0][0]))
        for name, values in feed.items():
            fdm.set(name, float(np.interp(sign * v_cmd, kt, values)))
        v_now = fdm.get("vtrue_kt")                # bin by the airspeed flown, not the one commanded
        centre = min(recs, key=lambda c: abs(c - v_now))
        if abs(centre - v_now) <= 0.5 * bin_kt:
            recs[centre].add(fdm, sl)
        if k > 0 and not tumbled_at:
            watch.check(k * fdm.dt_s)
            if watch.t_s is not None:
                tumbled_at.append((centre, v_now))

    stopped = loop.run(n, feed_forward, progress)
    failure = "" if stopped is None else f"diverged at {v_cmd:.1f} kt (t = {stopped.t_s:.2f} s): {stopped.error}"
    for v, res, _ in table:
        # a bin flown (before the flight diverged) has its result; one not flown has none; from the bin in which
        # the load tumbled on, each bin says so (a tumble is a result, never an amplitude)
        if tumbled_at and sign * (v - tumbled_at[0][0]) >= 0:
            rows[v] = _failed(v, mode, "tumbled", f"{tumble_verdict(watch.t_s)} at {tumbled_at[0][1]:.1f} kt")
            continue
        rows[v] = (recs[v].result(v, mode, res, fdm.dt_s, "ok") if recs[v].j >= 2 else
                   _failed(v, mode, "diverged", failure) if failure else
                   _failed(v, mode, "not flown", f"the airspeed flown never came within {0.5 * bin_kt:g} kt of {v:g} kt"))
    return [rows[float(v)] for v in centres]


def slack_bracket_kt(results: Sequence[SpeedResult]) -> tuple[float | None, float] | None:
    """(last sweep speed below it without rear-cable slack, first sweep speed with a rear cable slack at some
    time in the window); ``None`` if no rear cable slackens. (The minimum tension is clipped at zero, so
    interpolating it would only return the upper speed: refine the sweep near the bracket instead.)"""
    rs = sorted((r for r in results if r.ok and math.isfinite(r.rear_min_tension_lb)), key=lambda r: r.airspeed_kt)
    for i, r in enumerate(rs):
        if r.rear_min_tension_lb <= SLACK_TENSION_LB:
            return (rs[i - 1].airspeed_kt if i else None, r.airspeed_kt)
    return None


def slack_speed_kt(results: Sequence[SpeedResult]) -> float | None:
    """The rear-cable slack speed: the first sweep speed at which a rear cable goes slack; ``None`` if none."""
    b = slack_bracket_kt(results)
    return None if b is None else b[1]


def by_mode(results: Sequence[SpeedResult]) -> dict[str, list[SpeedResult]]:
    """The results grouped by mode, in the order the modes were flown, each sorted by airspeed."""
    out: dict[str, list[SpeedResult]] = {}
    for r in results:
        out.setdefault(r.mode, []).append(r)
    return {m: sorted(rs, key=lambda r: r.airspeed_kt) for m, rs in out.items()}


def failures(results: Sequence[SpeedResult]) -> list[SpeedResult]:
    """The speeds without a result ("no trim", "diverged"); a tumble is a result (:func:`tumbles`), not a failure."""
    return [r for r in results if not r.ok and r.status != "tumbled"]


def tumbles(results: Sequence[SpeedResult]) -> list[SpeedResult]:
    """The speeds whose load tumbled (``status`` "tumbled", the time in ``reason``)."""
    return [r for r in results if r.status == "tumbled"]


def summary(results: Sequence[SpeedResult]) -> dict:
    """Per mode: the rear-cable slack speed and bracket, the largest LCO amplitudes and forward hook force
    over the speeds flown (``None`` when no speed was), the speeds whose load tumbled (the first of them and each
    one's time) and the failed speeds with their reasons."""
    def worst(attr, rs):
        vals = [getattr(r, attr) for r in rs if r.ok and math.isfinite(getattr(r, attr))]
        return max(vals) if vals else None

    return {m: {"rear_cable_slack_speed_kt": slack_speed_kt(rs), "rear_cable_slack_bracket_kt": slack_bracket_kt(rs),
                "max_psi_amp_deg": worst("psi_amp_deg", rs), "max_phi_amp_deg": worst("phi_amp_deg", rs),
                "max_tau_fwd_g": worst("tau_fwd_max_g", rs), "max_hook_ft": worst("hook_max_ft", rs),
                "speeds_flown_kt": [r.airspeed_kt for r in rs if r.ok],
                "tumbled_from_kt": min((r.airspeed_kt for r in tumbles(rs)), default=None),
                "tumbled": {f"{r.airspeed_kt:g}": r.reason for r in tumbles(rs)},
                "failed": {f"{r.airspeed_kt:g}": f"{r.status}: {r.reason}" for r in failures(rs)}}
            for m, rs in by_mode(results).items()}


def write_report(results: Sequence[SpeedResult], out_json: Path, meta: dict | None = None,
                 cfg: Config | None = None) -> list[Path]:
    """``out_json`` (rows, summary, meta), a CSV table and a PNG of plots beside it (same stem); ``cfg``: the
    configuration flown (the plot's tumble and resolution thresholds, :func:`plot`)."""
    out_json = Path(out_json)
    check_output(out_json)
    doc = {"meta": meta or {}, "summary": summary(results), "rows": [r.report_row() for r in results]}
    out_csv, out_png = out_json.with_suffix(".csv"), out_json.with_suffix(".png")
    rows = [{k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.flat().items()}
            for r in results]
    fields = list(dict.fromkeys(k for row in sorted(rows, key=lambda row: "reason" in row) for k in row))
    table = io.StringIO(newline="")
    w = csv.DictWriter(table, fieldnames=fields, restval="")
    w.writeheader()
    w.writerows(rows)
    atomic_write(out_json, json.dumps(json_safe(doc), indent=2, allow_nan=False))
    atomic_write(out_csv, table.getvalue())
    atomic_write(out_png, lambda name: plot(results, name, cfg))
    return [out_json, out_csv, out_png]


MODE_COLORS = {"open loop": "tab:red", "ACH": "tab:blue", "ACH + cable length": "tab:green",
               "cable length": "tab:purple"}
TRIM_COLORS = ("black", "tab:orange", "tab:brown", "tab:gray", "tab:olive", "tab:cyan", "tab:pink")
STYLES = ("-", "--", ":", "-.")
TUMBLE_BAND = 4.0      # the amplitude panel's top, in tumble limits: the band above the limit holds the tumbles' marks
MARKERS = ("o", "s", "^", "v")


def tumbled(r: SpeedResult, tumble_deg: float) -> bool:
    """The load tumbled in the row's window: an attitude swung beyond ``tumble_deg`` (``sim.tumble_yaw_deg``:
    past it the inverted-V sling's cables would cross; in roll or pitch the box is on its side or end). Its
    half peak-to-peak is then no limit cycle's amplitude (it read 368 deg in roll at 150 kt with the ACH)."""
    return r.status == "tumbled" or (r.ok and max(r.psi_amp_deg, r.phi_amp_deg, r.theta_amp_deg) > tumble_deg)


def oscillates(r: SpeedResult, resolution_deg: float, tumble_deg: float) -> bool:
    """The load oscillates in the row's window: it swings in yaw by at least what an attitude instrument
    resolves (``validation.instrument_resolution_angle_deg``) and does not tumble; only then does its
    dominant yaw frequency name a limit cycle's frequency."""
    return r.ok and r.psi_amp_deg >= resolution_deg and not tumbled(r, tumble_deg)


def plot(results: Sequence[SpeedResult], out_png: Path, cfg: Config | None = None) -> Path:
    """:func:`figure` of ``results`` written to ``out_png``."""
    fig = figure(results, cfg)
    fig.savefig(out_png, dpi=100, format="png")
    pyplot().close(fig)
    return Path(out_png)


def figure(results: Sequence[SpeedResult], cfg: Config | None = None):
    """The sweep's plots (a matplotlib Figure): one colour per mode, one line style per quantity (the legend of each panel, below
    it, off the data), the failed speeds skipped and listed under the plots. A tumble (:func:`tumbled`) is a
    marker along the top of the amplitude panel, never an amplitude; the LCO frequency is drawn only where the
    load oscillates (:func:`oscillates`). ``cfg``: the configuration flown (default: the default load's)."""
    from matplotlib.lines import Line2D

    from conex_jsb.config import DEFAULT_LOAD, load_config
    plt = pyplot()
    cfg = cfg or load_config(DEFAULT_LOAD)
    tumble_deg = float(cfg.sim.tumble_yaw_deg)
    resolution_deg = float(cfg.value("validation.instrument_resolution_angle_deg"))
    nan = float("nan")

    def amplitude_of(attr):
        return lambda r: nan if tumbled(r, tumble_deg) else getattr(r, attr)

    def lco_frequency(r):
        return r.lco_frequency_radps if oscillates(r, resolution_deg, tumble_deg) else nan

    modes = by_mode(results)
    colors = {m: MODE_COLORS.get(m.removesuffix(" (ramp)"), f"C{i}") for i, m in enumerate(modes)}
    fig, axs = plt.subplots(2, 3, figsize=(16, 10.5), constrained_layout=True)

    def legend_below(ax, handles, ncol=2):
        """The panel's legend under its x axis: never over its data."""
        ax.legend(handles=handles, fontsize=8, ncol=ncol, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  frameon=False)

    def panel(ax, quantities, title, ylabel, mode_names=None, twin=None):
        """``quantities``: (attribute or function of a row, label, scale) drawn for each mode."""
        for m in (mode_names or modes):
            rs = [r for r in modes[m] if r.ok]
            v = [r.airspeed_kt for r in rs]
            for k, (attr, _, scale) in enumerate(quantities):
                y = [(attr(r) if callable(attr) else getattr(r, attr)) * scale for r in rs]
                (twin if twin is not None and k == len(quantities) - 1 else ax).plot(
                    v, y, STYLES[k], marker=MARKERS[k], ms=3.5, lw=1.4, color=colors[m])
        handles = [Line2D([], [], ls=STYLES[k], marker=MARKERS[k], ms=3.5, color="0.25", label=label)
                   for k, (_, label, _) in enumerate(quantities)]
        legend_below(ax, handles)
        ax.set_title(title, fontsize=11)
        ax.set_ylabel(ylabel)

    first = next(iter(modes))
    trim_rows = [r for r in modes[first] if r.ok]
    ax = axs[0, 0]
    v = [r.airspeed_kt for r in trim_rows]
    names = list(next((r.controls_deg for r in trim_rows if r.controls_deg), {}))
    series = [("pitch", [r.theta_trim_deg for r in trim_rows]), ("roll", [r.phi_trim_deg for r in trim_rows]),
              ("long. cyclic", [r.long_cyclic_deg for r in trim_rows])]
    series += [(n.removeprefix("trim_").removesuffix("_deg").replace("_", " "),
                [r.controls_deg.get(n, float("nan")) for r in trim_rows]) for n in names]
    for k, (label, y) in enumerate(series):      # colours apart from the modes'
        ax.plot(v, y, STYLES[k % 2], marker=MARKERS[k % 4], ms=3, lw=1.3, color=TRIM_COLORS[k % len(TRIM_COLORS)],
                label=label)
    legend_below(ax, ax.get_legend_handles_labels()[0], ncol=4)
    ax.set_title("aircraft trim attitude and controls\n(the same trim in every mode)", fontsize=11)
    ax.set_ylabel("deg")

    panel(axs[0, 1], [("tau_fwd_mean_g", "forward hook, mean", 1), ("tau_rear_mean_g", "rear hook, mean", 1),
                      ("tau_fwd_max_g", "forward hook, max", 1), ("tau_rear_min_g", "rear hook, min", 1)],
          "hook forces", "g (load weights)")
    amps = [getattr(r, a) for r in results if r.ok and not tumbled(r, tumble_deg)
            for a in ("psi_amp_deg", "phi_amp_deg", "theta_amp_deg")]
    tumbles = {m: [r.airspeed_kt for r in rs if tumbled(r, tumble_deg)] for m, rs in modes.items()}
    wide = max((a for a in amps if math.isfinite(a)), default=0.0) > 30.0 or any(tumbles.values())
    ax = axs[0, 2]
    panel(ax, [(amplitude_of("psi_amp_deg"), "yaw psi", 1), (amplitude_of("phi_amp_deg"), "roll phi", 1),
               (amplitude_of("theta_amp_deg"), "pitch theta", 1)],
          "load LCO amplitude (half peak-to-peak)", "deg (linear to 10, then logarithmic)" if wide else "deg")
    if wide:      # a few deg and a swing of tens of degrees both readable
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_ylim(bottom=0.0)
    if any(tumbles.values()):
        # no amplitude reaches the tumble limit (beyond it a row is a tumble): above it, a band of markers, a row
        # per mode, in axes height (a position, not a value)
        ax.set_ylim(0.0, TUMBLE_BAND * tumble_deg)
        ax.axhline(tumble_deg, color="0.4", ls=(0, (4, 3)), lw=0.9)
        ax.text(0.01, 0.985, f"X: the load tumbled (an attitude beyond {tumble_deg:g} deg, the dashed line): "
                             "no amplitude", transform=ax.transAxes, fontsize=8, va="top")
        for k, (m, v) in enumerate((m, v) for m, v in tumbles.items() if v):
            ax.plot(v, [0.92 - 0.045 * k] * len(v), "X", ms=7, color=colors[m], transform=ax.get_xaxis_transform())
    ax = axs[1, 0]
    tw = ax.twinx()
    panel(ax, [("rear_min_tension_lb", "min rear-cable tension (left)", 1),
               ("rear_slack_fraction", "fraction of window slack (right)", 1)], "rear-cable slack", "lb", twin=tw)
    tw.set_ylabel("fraction of the window")
    tw.set_ylim(-0.05, 1.05)
    for m, rs in modes.items():
        s = slack_speed_kt(rs)
        if s is not None:
            ax.axvline(s, color=colors[m], lw=0.8, alpha=0.6)
    controlled = [m for m in modes if m != "open loop" and not m.startswith("open loop")]
    ax = axs[1, 1]
    if controlled:
        panel(ax, [("hook_max_ft", "max |Y|", 1), ("hook_rms_ft", "rms Y", 1)],
              "forward (ACH) hook displacement", "ft", mode_names=controlled)
    else:
        ax.set_title("forward (ACH) hook displacement", fontsize=11)
        ax.text(0.5, 0.5, "open loop only: no hook controller flown\n(conex-jsb sweep without --open-loop "
                          "compares the ACH)", ha="center", va="center", transform=ax.transAxes, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    ax = axs[1, 2]
    tw2 = ax.twinx()
    panel(ax, [("aircraft_phi_amp_deg", "aircraft roll amplitude (left)", 1),
               ("aircraft_psi_amp_deg", "aircraft yaw amplitude (left)", 1),
               (lco_frequency, "load LCO frequency (right; where the load oscillates)", 1)],
          "airframe motion; load LCO frequency", "deg", twin=tw2)
    tw2.set_ylabel("rad/s")
    for ax in axs.flat:
        ax.set_xlabel("airspeed, kt")
        ax.grid(True, alpha=0.3)
    # the title is the modes' legend: one colour per mode across all panels
    fig.legend(handles=[Line2D([], [], color=colors[m], lw=3, label=m) for m in modes], loc="outside upper center",
               ncol=len(modes), fontsize=10, frameon=False, title_fontsize=13,
               title="CH-47 host with the slung CONEX: full-aircraft speed sweep; colour = mode")
    failed = failures(results)
    if failed:
        text = "no result, not plotted: " + "; ".join(f"{r.mode} {r.airspeed_kt:g} kt ({r.status})" for r in failed)
        fig.get_layout_engine().set(rect=(0, 0.035, 1, 0.965))
        fig.text(0.5, 0.005, text if len(text) < 240 else text[:237] + "...", ha="center", va="bottom",
                 fontsize=9, color="tab:red")
    return fig
