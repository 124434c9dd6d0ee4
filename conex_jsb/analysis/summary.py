"""The summary of a measured run a command prints with ``--json``: its files, samples, status and LCO."""

from __future__ import annotations

from pathlib import Path


def run_summary(path: Path, status: str, window_s: float, **extra) -> dict:
    """The ``--json`` summary of a measured run written to ``path`` (read back through runfile.read_run): the
    files, samples, status, and the LCO (conex_jsb.analysis.lco) over the last ``window_s``; a run whose load
    tumbled (``status`` "tumbled", its time and verdict in ``extra``) has no LCO: ``lco`` is null."""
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
    if status != "tumbled" and len(run.t_s) >= MIN_WINDOW_SAMPLES:             # the window holds at least the samples the analysis needs
        window_s = max(window_s, float(run.t_s[-1] - run.t_s[-MIN_WINDOW_SAMPLES]))
        lco = lco_analysis(run.t_s, run.channels, window_s).as_dict()
        out["lco"] = {k: lco[k] for k in ("window_s", "amplitude_deg", "lco_frequency_rad_s", "min_rear_tension_lb",
                                          "slack_fraction")}
    return out
