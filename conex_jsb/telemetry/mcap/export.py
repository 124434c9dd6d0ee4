"""``conex-jsb log export``: an MCAP log as the measured-run CSV + TOML sidecar
of docs/model.md, so a logged run can feed the validation workflow."""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from ...runfile import split_column
from ..sink import CONTROLLER_PREFIXES, LOAD_COLUMNS
from .reader import LogContents, load_log, run_config

_SOURCES = ("/conex/load_state", "/conex/hook_forces", "/conex/cable_tensions", "/conex/controllers")


def _exported(name: str) -> bool:
    """A docs/model.md load column, or a controller signal with a unit (the CSV's; the on flags have none)."""
    if name in LOAD_COLUMNS:
        return True
    try:
        return name.startswith(CONTROLLER_PREFIXES) and bool(split_column(name))
    except ValueError:
        return False


def rows(c: LogContents) -> tuple[list[str], list[dict[str, float]]]:
    """The load's columns (LOAD_COLUMNS order), then the controllers' signals as the simulation named them."""
    by_time: dict[int, dict[str, float]] = {}
    names: dict[str, None] = {}
    for topic in _SOURCES:
        for _, log_ns, msg in c.iter_json(topic):
            row = by_time.setdefault(log_ns, {})
            for k, v in msg.items():
                if v is not None and _exported(k):
                    row[k] = float(v)
                    names[k] = None
    columns = [k for k in LOAD_COLUMNS if k in names] + [k for k in names if k not in LOAD_COLUMNS]
    return columns, [by_time[t] for t in sorted(by_time)]


def export(log: str | Path, csv_path: str | Path, description: str | None = None) -> dict[str, Any]:
    """Write ``csv_path`` and its sidecar (same stem, .toml). Returns a summary.
    A damaged log exports what it holds; the sidecar notes the damage."""
    csv_path = Path(csv_path)
    if csv_path.suffix.lower() != ".csv":
        raise ValueError(f"--out {csv_path}: a log exports as CSV (the cells of a damaged log's partial rows stay "
                         f"empty); allowed: a path ending in .csv")
    c = load_log(log)
    columns, data = rows(c)
    if not data:
        raise ValueError(f"{log}: no load samples to export" + (f" ({c.problem})" if c.problem else ""))
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in data:
            w.writerow(["" if (v := r.get(k)) is None or not math.isfinite(v) else repr(v) for k in columns])
    cfg = run_config(c)
    sidecar = csv_path.with_suffix(".toml")
    sidecar.write_text(_sidecar(cfg, data, description or f"exported from {Path(log).name}", c.problem))
    return {"rows": len(data), "columns": columns, "sidecar": str(sidecar), "problem": c.problem}


def _sidecar(cfg: Mapping[str, Any], data: list[dict[str, float]], description: str,
             problem: str | None) -> str:
    tree = cfg.get("config") if isinstance(cfg.get("config"), Mapping) else cfg   # meta = {"config": tree, ...}
    load = cfg.get("load_name") or tree.get("load_name") or cfg.get("preset") or cfg.get("load")
    if isinstance(load, Mapping):
        load = load.get("name") or load.get("preset")
    airspeeds = [r["airspeed_kt"] for r in data if "airspeed_kt" in r and math.isfinite(r["airspeed_kt"])]
    run = {"description": description, **({"load": load} if isinstance(load, str) else {}), "scale": 1,
           **({"airspeed_kt": sum(airspeeds) / len(airspeeds)} if airspeeds else {})}
    rig = next((t["rig"] for t in (cfg, tree) if isinstance(t.get("rig"), Mapping)), {})
    rig = {k: rig[k] for k in ("cable_length_ft", "hook_separation_in", "rear_hook_raise_in") if k in rig}
    return ("# measured-run sidecar (docs/model.md), written by conex-jsb log export\n"
            + (f"# the log was damaged: {problem}\n" if problem else "")
            + tomli_w.dumps({"run": run, **({"rig": rig} if rig else {})}))
