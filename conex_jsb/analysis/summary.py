"""The summary of a measured run a command prints with ``--json``: its files, samples, status and LCO; the
configuration a run declares and the window over which its limit cycle is measured (``lco`` and the
summaries alike: after its controllers have settled)."""

from __future__ import annotations

from pathlib import Path

from ..schema import NONNEGATIVE, Field, check


def run_config(run):
    """The configuration a run declares: its sidecar's load preset plus every section it overrides
    (:func:`conex_jsb.config.sidecar_config`)."""
    from ..config import sidecar_config
    return sidecar_config(run.sidecar, run.path.with_suffix(".toml"))


LCO_WINDOW_S = 30.0     # lco's default window: the run's last 30 s (about 20 periods of the tunnel LCO)


def settled_window_s(run, window_s: float = LCO_WINDOW_S) -> tuple[float, str | None]:
    """The last ``window_s`` of ``run``, cut to start once its controllers have settled: after the last
    switch-on or switch-off its sidecar declares (``run.controllers.*.on_s``/``off_s``) plus the
    configuration's ``controllers.design.settling_s`` (a window over the switch-on transient would report it
    as a limit cycle). Returns the window, s, and a note saying why it is shorter (``None`` if it is not);
    ValueError when the run ends before its controllers settle."""
    t_end = float(run.t_s[-1])
    controllers = run.sidecar.get("run", {}).get("controllers", {})
    switches = [float(c[k]) for c in controllers.values() if isinstance(c, dict) for k in ("on_s", "off_s")
                if isinstance(c.get(k), (int, float)) and c[k] < t_end]
    if not switches:
        return window_s, None
    settle_s = check("controllers.design.settling_s", run_config(run).value("controllers.design.settling_s"),
                     Field("number", range=NONNEGATIVE))
    start = max(switches) + settle_s
    if start >= t_end:
        raise ValueError(f"{run.path}: its last controller switch is at {max(switches):g} s and the run settles "
                         f"{settle_s:g} s later (controllers.design.settling_s), after its end at {t_end:g} s: no "
                         "settled window; run longer or give --window S")
    if t_end - start >= window_s:
        return window_s, None
    return t_end - start, (f"the window starts {settle_s:g} s after the last controller switch at "
                           f"{max(switches):g} s (controllers.design.settling_s)")


def run_summary(path: Path, status: str, window_s: float, **extra) -> dict:
    """The ``--json`` summary of a measured run written to ``path`` (read back through runfile.read_run): the
    files, samples, status, and the LCO (conex_jsb.analysis.lco) over the last ``window_s``, cut to start once
    the run's controllers have settled (:func:`settled_window_s`; none, with a note, if they never do); a run
    whose load tumbled (``status`` "tumbled", its time and verdict in ``extra``) has no LCO: ``lco`` is null."""
    from ..runfile import RunFileError, read_run
    from .lco import MIN_WINDOW_SAMPLES, lco_analysis
    try:
        run = read_run(path)
    except RunFileError as err:
        if status == "ok":
            raise
        # a run that diverged at once recorded too little to read back: say so, keep its status
        return {"status": status, "out": str(path), "sidecar": str(Path(path).with_suffix(".toml")),
                "samples": None, "lco": None, "note": " ".join(str(err).split()), **extra}
    out = {"status": status, "out": str(path), "sidecar": str(Path(path).with_suffix(".toml")),
           "samples": int(len(run.t_s)), "t_end_s": float(run.t_s[-1]), **extra}
    out["lco"] = None                              # too short a run to tell
    if status == "tumbled":                        # a tumble is a result, never an amplitude
        return out
    try:
        window_s, _ = settled_window_s(run, window_s)
    except ValueError as err:                      # the run ends before its controllers settle: no LCO to tell
        out["lco_note"] = " ".join(str(err).split())
        return out
    if len(run.t_s) >= MIN_WINDOW_SAMPLES:             # the window holds at least the samples the analysis needs
        window_s = max(window_s, float(run.t_s[-1] - run.t_s[-MIN_WINDOW_SAMPLES]))
        lco = lco_analysis(run.t_s, run.channels, window_s).as_dict()
        out["lco"] = {k: lco[k] for k in ("window_s", "amplitude_deg", "lco_frequency_rad_s", "min_rear_tension_lb",
                                          "slack_fraction")}
    return out
