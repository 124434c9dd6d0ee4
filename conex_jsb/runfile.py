"""Measured-run files (MODEL.md "Measured-run files"): a CSV of ``quantity_unit`` columns plus a TOML sidecar.

The writer puts both files in place atomically (temporary name, then rename), so a reader never sees a
partial file. The reader takes units from the column names, converts to internal units (ft, s, lb, rad,
rad/s, ft/s, g), Froude-scales model-scale data (``scale = N``) to full scale, and names the row, column and
problem of a bad file.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .config import to_toml
from .units import ALLOWED_UNITS, from_internal, model_to_full, to_internal, unit_kind

# quantity -> (kind, unit written by the simulation)
QUANTITIES: dict[str, tuple[str, str]] = {
    "t": ("time", "s"), "airspeed": ("velocity", "kt"), "y_hook_fwd": ("length", "ft"), "y_cmd": ("length", "ft"),
    "phi": ("angle", "deg"), "theta": ("angle", "deg"), "psi": ("angle", "deg"),
    "p": ("angular_rate", "dps"), "q": ("angular_rate", "dps"), "r": ("angular_rate", "dps"),
    "tau_fwd": ("force_ratio", "g"), "tau_rear": ("force_ratio", "g"),
    "theta_fwd": ("angle", "deg"), "phi_fwd": ("angle", "deg"), "theta_rear": ("angle", "deg"),
    "phi_rear": ("angle", "deg"),
    "T1": ("force", "lb"), "T2": ("force", "lb"), "T3": ("force", "lb"), "T4": ("force", "lb"),
    "x": ("length", "ft"), "y": ("length", "ft"), "z": ("length", "ft"),
    "u": ("velocity", "fps"), "v": ("velocity", "fps"), "w": ("velocity", "fps"),
}


class RunFileError(ValueError):
    """A measured-run file is malformed; the message names the file, row, column and problem."""


@dataclass
class MeasuredRun:
    """A run in internal units: ``channels[quantity]`` arrays, full scale; ``sidecar`` the declared TOML."""

    path: Path
    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    sidecar: dict[str, Any]
    units: dict[str, str] = field(default_factory=dict)  # quantity -> unit as found in the file
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # columns outside MODEL.md's quantities

    def has(self, quantity: str) -> bool:
        return quantity in self.channels


def split_column(name: str) -> tuple[str, str]:
    """``'phi_deg'`` -> (``'phi'``, ``'deg'``); ValueError if the unit suffix is missing or not allowed."""
    quantity, sep, unit = name.rpartition("_")
    if not sep or unit not in ALLOWED_UNITS:
        raise ValueError(f"column '{name}' has no allowed unit suffix; allowed units: {', '.join(ALLOWED_UNITS)}")
    return quantity, unit


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_run(csv_path: str | Path, columns: Mapping[str, np.ndarray], sidecar: Mapping[str, Any]) -> Path:
    """Write ``columns`` (``quantity_unit`` -> values, already in that unit) and the sidecar ``<stem>.toml``.

    Both files appear only complete. Returns the sidecar's path.
    """
    csv_path = Path(csv_path)
    names = list(columns)
    for name in names:
        split_column(name)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data]
    toml_path = csv_path.with_suffix(".toml")
    _atomic_write(toml_path, to_toml(dict(sidecar)))
    _atomic_write(csv_path, "\n".join(lines) + "\n")
    return toml_path


# quantity -> (CSV column, factor from internal units), computed once
_WRITE_COLUMNS = {q: (f"{q}_{u}", float(from_internal(1.0, u))) for q, (_, u) in QUANTITIES.items()}


def columns_from_internal(values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Internal-unit channels (by quantity) -> CSV columns in the units the simulation writes."""
    out: dict[str, np.ndarray] = {}
    for quantity, (column, factor) in _WRITE_COLUMNS.items():
        if quantity in values:
            out[column] = np.asarray(values[quantity], dtype=float) * factor
    return out


def read_run(csv_path: str | Path, sidecar_path: str | Path | None = None) -> MeasuredRun:
    """Read a measured run (CSV + TOML sidecar); full scale and internal units on return."""
    csv_path = Path(csv_path)
    sidecar_path = Path(sidecar_path) if sidecar_path else csv_path.with_suffix(".toml")
    if not csv_path.exists():
        raise RunFileError(f"{csv_path}: file does not exist")
    sidecar: dict[str, Any] = {}
    if sidecar_path.exists():
        try:
            sidecar = tomllib.loads(sidecar_path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise RunFileError(f"{sidecar_path}: {err}") from None
    scale = sidecar.get("run", {}).get("scale", 1)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale >= 1):
        raise RunFileError(f"{sidecar_path}: key 'run.scale' = {scale!r} must be a number >= 1 "
                           f"(1 = full scale, 11 = the tunnel model)")
    with csv_path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise RunFileError(f"{csv_path}: the file is empty (no header row)")
    header = [h.strip() for h in rows[0]]
    parsed: list[tuple[str, str]] = []
    for col, name in enumerate(header, start=1):
        try:
            parsed.append(split_column(name))
        except ValueError as err:
            raise RunFileError(f"{csv_path}: row 1, column {col}: {err}") from None
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise RunFileError(f"{csv_path}: row 1: column '{dup}' appears more than once")
    if ("t", "s") not in parsed:
        raise RunFileError(f"{csv_path}: row 1: a time column 't_s' is required")
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise RunFileError(f"{csv_path}: row {r}: {len(row)} fields, the header has {len(header)}")
        for c, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise RunFileError(f"{csv_path}: row {r}, column {c + 1} ('{header[c]}'): '{cell}' is not a number") \
                    from None
            if not math.isfinite(v):
                raise RunFileError(f"{csv_path}: row {r}, column {c + 1} ('{header[c]}'): value {cell} is not finite")
            data[r - 2, c] = v
    if data.shape[0] < 2:
        raise RunFileError(f"{csv_path}: fewer than 2 data rows")
    channels: dict[str, np.ndarray] = {}
    extra: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for c, (quantity, unit) in enumerate(parsed):
        kind = unit_kind(unit)
        if quantity in QUANTITIES and QUANTITIES[quantity][0] != kind:
            raise RunFileError(f"{csv_path}: row 1, column {c + 1} ('{header[c]}'): unit '{unit}' is a {kind}; "
                               f"quantity '{quantity}' needs a {QUANTITIES[quantity][0]}")
        values = model_to_full(to_internal(data[:, c], unit), kind, scale)
        (channels if quantity in QUANTITIES else extra)[quantity] = values
        units[quantity] = unit
    t = channels.pop("t")
    return MeasuredRun(csv_path, t, channels, sidecar, units, extra)
