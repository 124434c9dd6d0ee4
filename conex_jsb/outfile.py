"""Output files of the commands: checked before a run starts.

:func:`check_output` fails at once, naming the folder, when an output cannot be written (its folder
missing, not a folder, or not writable): a run never computes for minutes and then loses its result,
and no folder is created behind the user's back. Files are put in place complete or not at all by
``runfile.atomic_write`` (measured runs by ``runfile.write_run``).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from .errors import OutputError


def check_output(path: str | Path, option: str = "--out") -> Path:
    """``path`` as a Path if it can be written: its folder exists and is writable and ``path`` is not a
    folder; else :class:`OutputError` naming ``option`` and the folder. The folder is never created."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise OutputError(f"{option} {path}: the folder '{folder}' {what}; create it first")
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder; give a file name")
    _probe(folder, f"{option} {path}: the folder '{folder}'")
    return path


def check_run_output(path: str | Path, force: bool = False, option: str = "--out") -> Path:
    """A measured run's ``path`` (:func:`check_output`) whose sidecar ``<stem>.toml`` is not another run's:
    ``run.parquet`` beside an existing ``run.csv`` would overwrite that run's sidecar, leaving ``run.csv``
    described by the new run's configuration. Refused with :class:`OutputError` unless ``force``; rewriting
    the same run file (its own sidecar) is allowed."""
    from .runfile import RUN_FORMATS
    path = check_output(path, option)
    sidecar = path.with_suffix(".toml")
    others = [path.with_suffix(s) for s in RUN_FORMATS if s != path.suffix.lower()]
    owner = next((o for o in others if o.exists()), None)
    if owner is not None and sidecar.exists() and not force:
        raise OutputError(f"{option} {path}: its sidecar {sidecar} is the sidecar of the run {owner}; give "
                          "another name, or --force to overwrite it")
    return path


def add_force_arg(p) -> None:
    """``--force``: a run may overwrite the sidecar of another run of the same name (:func:`check_run_output`)."""
    p.add_argument("--force", action="store_true",
                   help="overwrite the sidecar TOML of another run of the same name (run.csv beside run.parquet)")


def _probe(folder: Path, what: str) -> None:
    """Create and remove a file in ``folder`` (``os.access`` answers yes to root on read-only places)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".conex-probe.", dir=folder)
    except OSError as err:
        raise OutputError(f"{what} is not writable ({err.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """A results folder ``path`` that may be created: its parent exists and is writable, or it exists as a
    writable folder; else :class:`OutputError` naming ``option`` and the folder."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{option} {path}: is a file, not a folder")
        _probe(path, f"{option} {path}: the folder")
        return path
    check_output(path, option)
    return path


def json_safe(o):
    """``o`` with numpy scalars and arrays as Python numbers and lists, non-finite numbers as ``None``
    (a JSON document holds no NaN)."""
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if hasattr(o, "tolist") and not isinstance(o, (str, bytes)):       # numpy arrays and scalars
        return json_safe(o.tolist())
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, Path):
        return str(o)
    return o
