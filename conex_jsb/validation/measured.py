"""Measured runs for validation: read (CSV + sidecar, or the project's MCAP logs), regularise the time base,
and build the declared configuration.

Reading itself is :func:`conex_jsb.runfile.read_run` (units from the column names, Froude scaling of
``scale = N`` data, errors naming row and column); MCAP logs go through the telemetry exporter first.
This module adds what validation needs on top: duplicated time stamps are merged, a time base that runs
backwards is an error naming the row, irregular sampling is resampled onto a uniform grid, and every such
repair is reported in ``notes``.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import Config, sidecar_config
from ..runfile import AIRCRAFT_QUANTITIES, QUANTITIES, MeasuredRun, RunFileError, read_run
from ..units import kt_to_fps

INPUT_QUANTITIES = ("airspeed", "y_cmd", "y_hook_fwd") + AIRCRAFT_QUANTITIES
STATION_KEYS = ("hook_fwd_b_ft", "hook_rear_b_ft")   # [aircraft]: hook stations from the aircraft c.g., body axes


def declared_instruments(run: MeasuredRun, sidecar_path: Path | None = None) -> dict[str, tuple[str, ...]]:
    """The run's instrument groups: the defaults by quantity with the sidecar's ``[instruments]`` applied
    (:func:`conex_jsb.effects.instruments.instrument_groups`; a bad group is an error naming the sidecar)."""
    from ..effects.instruments import instrument_groups
    where = sidecar_path or Path(run.path).with_suffix(".toml")
    return instrument_groups(run.sidecar.get("instruments"), str(where))


@dataclass
class PreparedRun:
    """A run on a uniform time grid, full scale, internal units; ``cfg`` is what the experimenter declared."""

    source: Path
    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    cfg: Config
    sidecar: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    instruments: dict[str, tuple[str, ...]] = field(default_factory=dict)   # instrument group -> quantities
    hook_stations_b_ft: np.ndarray | None = None   # (2, 3) a flight's hook stations (sidecar [aircraft])

    @property
    def dt_s(self) -> float:
        return float(self.t_s[1] - self.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def read_any(path: str | Path) -> MeasuredRun:
    """A measured-run CSV (with its sidecar) or a conex MCAP log, as a :class:`MeasuredRun`."""
    path = Path(path)
    if path.suffix.lower() == ".mcap":
        from ..telemetry.mcap.export import export
        with tempfile.TemporaryDirectory(prefix="conex-validate-") as tmp:
            csv_path = Path(tmp) / (path.stem + ".csv")
            export(path, csv_path)
            run = read_run(csv_path)
            run.path = path
            return run
    return read_run(path)


def regularise_time(run: MeasuredRun, max_jitter: float = 0.01) -> tuple[np.ndarray, dict[str, np.ndarray], list[str]]:
    """Merge duplicated time stamps (averaging their rows), reject time running backwards, and resample onto a
    uniform grid at the median interval when the spacing varies by more than ``max_jitter`` of it."""
    t = np.asarray(run.t_s, dtype=float)
    ch = {k: np.asarray(v, dtype=float) for k, v in run.channels.items()}
    notes: list[str] = []
    dt = np.diff(t)
    back = np.nonzero(dt < 0)[0]
    if back.size:
        i = int(back[0])
        raise RunFileError(f"{run.path}: row {i + 3}, column 't_s': time {t[i + 1]:g} s runs backwards "
                           f"(previous row {t[i]:g} s); sort the file or remove the row")
    dup = np.nonzero(dt == 0)[0]
    if dup.size:
        keep = np.concatenate([[True], dt > 0])
        groups = np.cumsum(keep) - 1
        counts = np.bincount(groups)
        conflicting = 0
        for k, v in ch.items():
            merged = np.bincount(groups, weights=v) / counts
            conflicting += int(np.sum(np.abs(v - merged[groups]) > 1e-12 * (1 + np.abs(v))))
            ch[k] = merged
        t = t[keep]
        notes.append(f"{dup.size} duplicated time stamp(s) (first at row {int(dup[0]) + 3}, t = {run.t_s[dup[0]]:g} s) "
                     f"merged by averaging" + (f"; {conflicting} value(s) differed between duplicates" if conflicting else ""))
    if t.size < 10:
        raise RunFileError(f"{run.path}: only {t.size} distinct time stamps; at least 10 are needed")
    dt = np.diff(t)
    h = float(np.median(dt))
    jitter = float(np.max(np.abs(dt - h)) / h)
    if jitter > max_jitter:
        n = int(math.floor((t[-1] - t[0]) / h + 1e-9)) + 1
        grid = t[0] + h * np.arange(n)
        gaps = np.nonzero(dt > 3 * h)[0]
        ch = {k: np.interp(grid, t, v) for k, v in ch.items()}
        msg = f"irregular time stamps (spacing varies by up to {100 * jitter:.0f} % of the median {h:g} s): " \
              f"resampled linearly onto a uniform {h:g} s grid ({n} samples)"
        if gaps.size:
            msg += f"; {gaps.size} gap(s) longer than 3 intervals, the longest {dt.max():g} s at t = {t[int(np.argmax(dt))]:g} s, " \
                   f"were interpolated across"
        notes.append(msg)
        t = grid
    return t, ch, notes


def declared_config(run: MeasuredRun, sidecar_path: Path | None = None,
                    overrides: Mapping[str, Any] | None = None) -> Config:
    """The configuration the sidecar declares: ``run.load`` selects the preset, every other table overrides it."""
    cfg = sidecar_config(run.sidecar, sidecar_path or Path(run.path).with_suffix(".toml"))
    return cfg.replace(dict(overrides)) if overrides else cfg


def prepare(path: str | Path, overrides: Mapping[str, Any] | None = None) -> PreparedRun:
    """Read, regularise and attach the declared configuration; the airspeed comes from its column or from the
    sidecar's ``run.airspeed_kt`` (full scale)."""
    run = read_any(path)
    t, ch, notes = regularise_time(run)
    cfg = declared_config(run, overrides=overrides)
    groups = declared_instruments(run)
    if "airspeed" not in ch:
        v_kt = run.sidecar.get("run", {}).get("airspeed_kt")
        if isinstance(v_kt, bool) or not isinstance(v_kt, (int, float)) or not math.isfinite(v_kt) or v_kt < 0:
            raise RunFileError(f"{run.path}: no airspeed column (e.g. airspeed_kt) and the sidecar has no valid "
                               f"'run.airspeed_kt' (got {v_kt!r})")
        ch["airspeed"] = np.full_like(t, kt_to_fps(float(v_kt)))
        notes.append(f"no airspeed column: constant {float(v_kt):g} kt from the sidecar")
    stations = declared_stations(run, ch)
    if stations is not None:
        notes.append("flight: the recorded aircraft motion drives the hooks (stations from the sidecar's [aircraft])")
    outputs = [q for q in ch if q not in INPUT_QUANTITIES]
    if not outputs:
        raise RunFileError(f"{run.path}: no measured output channel (e.g. phi_deg, tau_fwd_g) to validate against")
    if "y_hook_fwd" not in ch and "y_cmd" not in ch:
        notes.append("no hook position or command column: the replay holds the forward hook at 0")
    return PreparedRun(Path(path), t, ch, cfg, run.sidecar, notes, groups, stations)


def declared_stations(run: MeasuredRun, channels: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """A flight's hook stations (2, 3) from the sidecar's ``[aircraft]`` table, or None for a tunnel run (no
    aircraft column). Aircraft columns without the full set, or without valid stations, are an error naming
    what is missing."""
    present = [q for q in AIRCRAFT_QUANTITIES if q in channels]
    if not present:
        return None
    where = Path(run.path).with_suffix(".toml")
    missing = [q for q in AIRCRAFT_QUANTITIES if q not in channels]
    if missing:
        raise RunFileError(f"{run.path}: a flight run needs every aircraft column; missing: {', '.join(missing)} "
                           f"(e.g. {missing[0]}_{QUANTITIES[missing[0]][1]})")
    table = run.sidecar.get("aircraft", {})
    rows = []
    for key in STATION_KEYS:
        v = table.get(key) if isinstance(table, Mapping) else None
        ok = isinstance(v, list) and len(v) == 3 and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                          and math.isfinite(c) for c in v)
        if not ok:
            raise RunFileError(f"{where}: key 'aircraft.{key}' = {v!r} must be 3 finite numbers (ft, aircraft "
                               f"body axes from its c.g.: x forward, y right, z down)")
        rows.append([float(c) for c in v])
    return np.array(rows)
