"""Measured-run files (docs/model.md "Measured-run files"): a CSV (or Parquet file) of ``quantity_unit`` columns plus
a TOML sidecar.

The writer puts both files in place atomically (temporary name, then rename), so a reader never sees a
partial file. The reader takes units from the column names, converts to internal units (ft, s, lb, rad,
rad/s, ft/s, g), Froude-scales model-scale data (``scale = N``) to full scale, and names the row, column and
problem of a bad file.
"""

from __future__ import annotations

import csv
import math
import os
import secrets
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .channels import AIRCRAFT_QUANTITIES, QUANTITIES  # noqa: F401 (the run file's quantities)
from .errors import ConfigError
from .schema import to_toml
from .units import ALLOWED_UNITS, from_internal, model_to_full, to_internal, unit_kind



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
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # columns outside docs/model.md's quantities

    def has(self, quantity: str) -> bool:
        return quantity in self.channels


def split_column(name: str) -> tuple[str, str]:
    """``'phi_deg'`` -> (``'phi'``, ``'deg'``); ValueError if the unit suffix is missing or not allowed."""
    quantity, sep, unit = name.rpartition("_")
    if not sep or unit not in ALLOWED_UNITS:
        raise ValueError(f"column '{name}' has no allowed unit suffix; allowed units: {', '.join(ALLOWED_UNITS)}")
    return quantity, unit


#: The file formats of a measured run, by suffix: the same columns either way, the sidecar beside it.
RUN_FORMATS = (".csv", ".parquet")

# significant digits the CSV keeps: the round trip is exact to 5e-10 relative, far below any sensor
CSV_DIGITS = 10


def run_format(path: str | Path) -> str:
    """``'.csv'`` or ``'.parquet'`` from the file name; ValueError naming the file otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in RUN_FORMATS:
        raise ValueError(f"{path}: a run file must end in {' or '.join(RUN_FORMATS)} (got '{Path(path).suffix}')")
    return suffix


def atomic_write(path: Path, data: str | bytes | Callable[[str], None]) -> None:
    """Put ``path`` in place complete or not at all: ``data`` (text, bytes, or a function writing a file of
    the name it is given) goes to a temporary name in the same folder, which is then renamed. The file gets
    the usual mode (0666 less the umask), as an ordinary ``open`` would give it."""
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.part"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            continue
    try:
        if callable(data):
            os.close(fd)
            data(str(tmp))
        else:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def aircraft_columns(state: Mapping[str, float]) -> dict[str, float]:
    """The aircraft quantities (internal units, by quantity) as CSV columns in the units the simulation
    writes."""
    return {f"{q}_{QUANTITIES[q][1]}": float(from_internal(state[q], QUANTITIES[q][1])) for q in AIRCRAFT_QUANTITIES
            if q in state}


def _csv_bytes(names: list[str], data: np.ndarray) -> bytes:
    from .numfmt import format_rows
    return (",".join(names) + "\n").encode("ascii") + format_rows(data, CSV_DIGITS)


def _write_parquet(names: list[str], data: np.ndarray) -> Callable[[str], None]:
    import pyarrow as pa                # imported on use: CSV runs never load pyarrow
    import pyarrow.parquet as pq
    table = pa.table({n: data[:, i] for i, n in enumerate(names)})
    return lambda tmp: pq.write_table(table, tmp)


def write_run(path: str | Path, columns: Mapping[str, np.ndarray], sidecar: Mapping[str, Any]) -> Path:
    """Write ``columns`` (``quantity_unit`` -> values, already in that unit) as ``path`` (``.csv``: values with
    10 significant digits; ``.parquet``: float64) and the sidecar ``<stem>.toml``.

    Both files appear only complete. Returns the sidecar's path.
    """
    path = Path(path)
    fmt = run_format(path)
    names = list(columns)
    for name in names:
        split_column(name)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    payload = _csv_bytes(names, data) if fmt == ".csv" else _write_parquet(names, data)
    toml_path = path.with_suffix(".toml")
    atomic_write(toml_path, to_toml(dict(sidecar)))
    atomic_write(path, payload)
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


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and values of a measured-run CSV; RunFileError naming the row (file line) and column."""
    lines = path.read_text(encoding="utf-8").splitlines()
    rows = list(csv.reader(lines[:1]))
    if not rows:
        raise RunFileError(f"{path}: the file is empty (no header row)")
    header = [h.strip() for h in rows[0]]
    _check_header(path, header, "row 1")
    fast = _parse_numbers(lines[1:], len(header))
    if fast is not None:
        return header, fast
    data = np.empty((len(lines) - 1, len(header)))      # cell by cell, to name the row and column at fault
    for r, row in enumerate(csv.reader(lines[1:]), start=2):
        if len(row) != len(header):
            raise RunFileError(f"{path}: row {r}: {len(row)} fields, the header has {len(header)}")
        for c, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise RunFileError(f"{path}: row {r}, column {c + 1} ('{header[c]}'): '{cell}' is not a number") \
                    from None
            if not math.isfinite(v):
                raise RunFileError(f"{path}: row {r}, column {c + 1} ('{header[c]}'): value {cell} is not finite")
            data[r - 2, c] = v
    return header, data


def _parse_numbers(lines: list[str], n_columns: int) -> np.ndarray | None:
    """The values of well-formed data lines, parsed in C (``numpy.loadtxt``, not cell by cell);
    None when any line is not ``n_columns`` finite numbers (blank lines included), so that the caller's
    cell-by-cell reading names the fault."""
    if len(lines) < 2:
        return None
    try:
        data = np.loadtxt(lines, delimiter=",", ndmin=2, comments=None, dtype=float)
    except ValueError:
        return None
    if data.shape != (len(lines), n_columns) or not np.isfinite(data).all():
        return None
    return data


def _read_parquet(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and values of a measured-run Parquet file; RunFileError naming the row (from 1) and column."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RunFileError(f"{path}: not a readable Parquet file ({first})") from None
    header = list(table.column_names)
    _check_header(path, header, "header")
    data = np.empty((table.num_rows, len(header)))
    for c, name in enumerate(header):
        col = table.column(c)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise RunFileError(f"{path}: column {c + 1} ('{name}'): type {col.type} is not a number")
        values = col.to_numpy(zero_copy_only=False).astype(float)   # nulls become NaN
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            r = int(bad[0])
            what = "is empty" if col.null_count and col[r].as_py() is None else f"value {values[r]} is not finite"
            raise RunFileError(f"{path}: row {r + 1}, column {c + 1} ('{name}'): {what}")
        data[:, c] = values
    return header, data


def _check_header(path: Path, header: list[str], where: str) -> None:
    for col, name in enumerate(header, start=1):
        try:
            split_column(name)
        except ValueError as err:
            raise RunFileError(f"{path}: {where}, column {col}: {err}") from None
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise RunFileError(f"{path}: {where}: column '{dup}' appears more than once")
    if "t_s" not in header:
        raise RunFileError(f"{path}: {where}: a time column 't_s' is required")


def read_run(path: str | Path, sidecar_path: str | Path | None = None) -> MeasuredRun:
    """Read a measured run (CSV or Parquet, + TOML sidecar); full scale and internal units on return."""
    path = Path(path)
    sidecar_path = Path(sidecar_path) if sidecar_path else path.with_suffix(".toml")
    if not path.exists():
        raise RunFileError(f"{path}: file does not exist")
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
    parquet = path.suffix.lower() == ".parquet"
    header, data = (_read_parquet if parquet else _read_csv)(path)
    where = "header" if parquet else "row 1"
    if data.shape[0] < 2:
        raise RunFileError(f"{path}: fewer than 2 data rows")
    channels: dict[str, np.ndarray] = {}
    extra: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for c, name in enumerate(header):
        quantity, unit = split_column(name)
        kind = unit_kind(unit)
        if quantity in QUANTITIES and QUANTITIES[quantity][0] != kind:
            raise RunFileError(f"{path}: {where}, column {c + 1} ('{name}'): unit '{unit}' is a {kind}; "
                               f"quantity '{quantity}' needs a {QUANTITIES[quantity][0]}")
        values = model_to_full(to_internal(data[:, c], unit), kind, scale)
        (channels if quantity in QUANTITIES else extra)[quantity] = values
        units[quantity] = unit
    t = channels.pop("t")
    return MeasuredRun(path, t, channels, sidecar, units, extra)


def read_hook_command(path) -> tuple:
    """A user's forward-hook command for ``--input csv``: (t_s, y_cmd_ft) from a measured-run file with a
    ``y_cmd`` column (ConfigError naming the option otherwise)."""
    if path is None:
        raise ConfigError("--input csv needs --input-csv FILE.csv (columns t_s and y_cmd_ft or y_cmd_m)")
    user = read_run(path)
    if not user.has("y_cmd"):
        raise ConfigError(f"--input-csv {path}: no y_cmd column (e.g. y_cmd_ft)")
    return user.t_s, user.channels["y_cmd"]
