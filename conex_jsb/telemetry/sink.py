"""The telemetry sink interface between the simulation and its outputs: ``open(meta)`` once (the run
configuration, a JSON-able mapping), ``write_columns(columns)`` per chunk of recorded samples (``{docs/model.md
column name: 1-d float array}``, ``t_s`` increasing; ``write(sample)`` is a chunk of one row), ``event(t_s,
kind, text)`` at any time, ``close()`` once (safe twice). Writing never blocks on I/O another party controls
(a ground station, the network): a sink copies what it needs and returns.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .. import units
from ..channels import LOAD_COLUMNS  # noqa: F401 (columns every recorded sample carries, in export order)
from ..control.signals import PREFIXES, SWITCHES, TELEMETRY_SIGNALS

#: The controller signals of CONEX_CONTROLLERS (control/signals.py: one list for every output).
CONTROLLER_COLUMNS = TELEMETRY_SIGNALS
#: The prefixes of every controller's signals (its block's other signals go to /conex/controllers too).
CONTROLLER_PREFIXES = PREFIXES

#: Event kinds the sinks know (others pass through as "other"), each with its MAVLink STATUSTEXT severity and
#: foxglove.Log level; "param": a ground station set a controller parameter (or was refused); "link": a
#: ground station's command refused for its signature.
EVENT_KINDS = {"controller": (5, 2), "slack": (4, 3), "divergence": (2, 4), "run": (6, 2), "param": (5, 2),
               "link": (4, 3), "other": (6, 2)}


def event_levels(kind: str, text: str) -> tuple[int, int]:
    """(MAV_SEVERITY, foxglove.Log level) of an event; a refused parameter set is a warning in both."""
    if kind == "param" and ("refused" in text or "no such parameter" in text):
        return 4, 3
    return EVENT_KINDS.get(kind, EVENT_KINDS["other"])


def value(sample: Mapping[str, float], key: str, default: float = math.nan) -> float:
    v = sample.get(key, default)
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


EARTH_RADIUS_FT = 6378137.0 * units.FT_PER_M     # WGS-84's equatorial radius


def place(x_ft, y_ft, z_ft, origin: tuple[float, float, float]):
    """(latitude deg, longitude deg, altitude ft) of a point of E (x north, y east, z down; ft; scalars or
    arrays) with E's origin at ``origin`` (latitude deg, longitude deg, altitude ft): flat about the origin,
    as a tunnel run's load stays within feet of it."""
    lat0, lon0, alt0 = origin
    return (lat0 + units.rad_to_deg(x_ft / EARTH_RADIUS_FT),
            lon0 + units.rad_to_deg(y_ft / (EARTH_RADIUS_FT * math.cos(units.deg_to_rad(lat0)))), alt0 - z_ft)


def has_aircraft(sample: Mapping[str, Any]) -> bool:
    return "lat_deg" in sample or any(k.startswith("ac_") for k in sample)


_TENSIONS = ("T1_lb", "T2_lb", "T3_lb", "T4_lb")


def n_rows(columns: Mapping[str, Any]) -> int:
    for v in columns.values():
        return len(v)
    return 0


def one_row(sample: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """One sample as a chunk of one row (``write`` is ``write_columns`` of it)."""
    values = np.fromiter(sample.values(), dtype=float, count=len(sample)).reshape(-1, 1)
    return dict(zip(sample, values))


def slack_masks(columns: Mapping[str, Any], n: int, threshold_lb: float) -> np.ndarray:
    """Per row, bit i set: cable i+1 at or below the threshold (NaN and absent: not slack)."""
    mask = np.zeros(n, dtype=np.int64)
    for bit, key in enumerate(_TENSIONS):
        t = columns.get(key)
        if t is not None:                                     # NaN compares false, without a warning
            mask |= (np.asarray(t, dtype=float) <= threshold_lb).astype(np.int64) << bit
    return mask


class ColumnsSink:
    """A sink whose one writing path is ``write_columns``; ``write`` of a sample is a chunk of one row."""

    def write(self, sample: Mapping[str, float]) -> None:
        self.write_columns(one_row(sample))


class EventDetector:
    """Turns row-to-row changes into events: a controller switched on or off, a cable went slack or took
    load again. Shared by the sinks so MAVLink STATUSTEXT and the MCAP events channel say the same thing."""

    def __init__(self, slack_threshold_lb: float):
        self.slack_threshold_lb = slack_threshold_lb
        self._prev_on: dict[str, bool] = {}
        self._prev_mask: int | None = None

    def chunk(self, columns: Mapping[str, Any], n: int, masks: np.ndarray | None = None
              ) -> list[tuple[int, str, str]]:
        """The events of a chunk of rows, as ``(row index, kind, text)`` in row order."""
        if n == 0:
            return []
        out: list[tuple[int, int, str, str]] = []
        for order, (key, label) in enumerate(SWITCHES):
            v = columns.get(key)
            if v is None:
                continue
            on = np.asarray(v, dtype=float) >= 0.5
            prev = self._prev_on.get(key)
            ext = np.concatenate(([on[0] if prev is None else prev], on))
            for i in np.flatnonzero(ext[1:] != ext[:-1]).tolist():
                out.append((i, order, "controller", f"{label} {'on' if on[i] else 'off'}"))
            self._prev_on[key] = bool(on[-1])
        mask = slack_masks(columns, n, self.slack_threshold_lb) if masks is None else masks
        prev_m = self._prev_mask
        ext_m = np.concatenate(([mask[0] if prev_m is None else prev_m], mask))
        for i in np.flatnonzero(ext_m[1:] != ext_m[:-1]).tolist():
            m, changed = int(ext_m[i + 1]), int(ext_m[i + 1] ^ ext_m[i])
            for b in range(4):
                if changed & (1 << b) and _TENSIONS[b] in columns:
                    out.append((i, 2 + b, "slack", f"cable {b + 1} {'slack' if m & (1 << b) else 'taut'}"))
        self._prev_mask = int(mask[-1])
        out.sort(key=lambda e: (e[0], e[1]))
        return [(i, kind, text) for i, _, kind, text in out]
