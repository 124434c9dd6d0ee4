"""The telemetry sink interface between the simulation and its outputs.

A run calls, in order::

    sink.open(meta)            # once: the run configuration (JSON-able mapping)
    sink.write(sample)         # at each recorded sample: MODEL.md column names -> float
    sink.event(t_s, kind, text)  # optional, any time: divergence, a controller switched ...
    sink.close()               # once; safe to call twice

``write`` must be cheap and must never block on I/O that another party
controls (a ground station, the network): implementations copy what they need
and return.

A sink may also offer ``write_columns(columns)``: a whole chunk of samples at
once, ``{column name: 1-d float array}`` (the same columns ``write`` gets as
keys, one row per sample, ``t_s`` increasing). It must do exactly what
``write`` of each row in turn would do, but decides with numpy which rows each
output needs and touches only those (``FanoutSink.write_columns`` falls back to
``write`` per row for sinks without it).
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Iterator, Mapping, Protocol, runtime_checkable

import numpy as np

#: Columns every recorded sample carries (MODEL.md), in the order exports use.
LOAD_COLUMNS = (
    "t_s", "airspeed_kt", "y_hook_fwd_ft", "y_cmd_ft", "phi_deg", "theta_deg", "psi_deg",
    "p_dps", "q_dps", "r_dps", "tau_fwd_g", "tau_rear_g", "theta_fwd_deg", "phi_fwd_deg",
    "theta_rear_deg", "phi_rear_deg", "T1_lb", "T2_lb", "T3_lb", "T4_lb",
    "x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps",
)
CONTROLLER_COLUMNS = ("ach_cmd_ft", "ach_on", "clc_dL_ft", "clc_on")
AIRCRAFT_PREFIX = "ac_"
AIRCRAFT_COLUMNS = ("lat_deg", "lon_deg", "alt_ft")

#: Event kinds the sinks know (others pass through as "other"); "param": a ground station set a controller
#: parameter (or was refused).
EVENT_KINDS = ("controller", "slack", "divergence", "run", "param", "other")


def is_refusal(kind: str, text: str) -> bool:
    """A ``param`` event that reports a refused set (shown as a warning: STATUSTEXT, foxglove.Log)."""
    return kind == "param" and ("refused" in text or "no such parameter" in text)


@runtime_checkable
class TelemetrySink(Protocol):
    def open(self, meta: Mapping[str, Any]) -> None: ...
    def write(self, sample: Mapping[str, float]) -> None: ...
    def event(self, t_s: float, kind: str, text: str) -> None: ...
    def close(self) -> None: ...


def value(sample: Mapping[str, float], key: str, default: float = math.nan) -> float:
    v = sample.get(key, default)
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def has_aircraft(sample: Mapping[str, Any]) -> bool:
    return "lat_deg" in sample or any(k.startswith(AIRCRAFT_PREFIX) for k in sample)


_TENSIONS = ("T1_lb", "T2_lb", "T3_lb", "T4_lb")
_SWITCHES = (("ach_on", "ACH"), ("clc_on", "cable-length controller"))


def n_rows(columns: Mapping[str, Any]) -> int:
    for v in columns.values():
        return len(v)
    return 0


def rows_of(columns: Mapping[str, Any]) -> Iterator[dict[str, float]]:
    """The samples (dicts) of a chunk of columns, row by row."""
    names = list(columns)
    if not names:
        return
    rows = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]).tolist()
    for row in rows:
        yield dict(zip(names, row))


def slack_masks(columns: Mapping[str, Any], n: int, threshold_lb: float) -> np.ndarray:
    """Per row, bit i set: cable i+1 at or below the threshold (NaN and absent: not slack)."""
    mask = np.zeros(n, dtype=np.int64)
    for bit, key in enumerate(_TENSIONS):
        t = columns.get(key)
        if t is not None:
            with np.errstate(invalid="ignore"):
                mask |= (np.asarray(t, dtype=float) <= threshold_lb).astype(np.int64) << bit
    return mask


class EventDetector:
    """Turns sample-to-sample changes into events: a controller switched on or
    off, a cable went slack or took load again. Shared by the sinks so MAVLink
    STATUSTEXT and the MCAP events channel say the same thing. Called at every
    sample, so it is kept lean."""

    def __init__(self, slack_threshold_lb: float = 1.0):
        self.slack_threshold_lb = slack_threshold_lb
        self._prev_on: dict[str, bool] = {}
        self._prev_mask: int | None = None
        self._present = 0

    def slack_mask(self, sample: Mapping[str, float]) -> int:
        """Bit i set: cable i+1 at or below the threshold (NaN and absent: not slack)."""
        thr = self.slack_threshold_lb
        mask = 0
        bit = 1
        for key in _TENSIONS:
            t = sample.get(key)
            if t is not None and t <= thr:      # NaN compares false
                mask |= bit
            bit <<= 1
        return mask

    def __call__(self, sample: Mapping[str, float]) -> list[tuple[str, str]]:
        out: list[tuple[str, str]] | None = None
        for key, label in _SWITCHES:
            v = sample.get(key)
            if v is not None:
                on = v >= 0.5
                prev = self._prev_on.get(key)
                if prev is not None and prev != on:
                    out = out or []
                    out.append(("controller", f"{label} {'on' if on else 'off'}"))
                self._prev_on[key] = on
        mask = self.slack_mask(sample)
        prev = self._prev_mask
        if prev is not None and mask != prev:
            changed = mask ^ prev
            for i in range(4):
                if changed & (1 << i) and _TENSIONS[i] in sample:
                    out = out or []
                    out.append(("slack", f"cable {i + 1} {'slack' if mask & (1 << i) else 'taut'}"))
        self._prev_mask = mask
        return out or []

    def chunk(self, columns: Mapping[str, Any], n: int, masks: np.ndarray | None = None
              ) -> list[tuple[int, str, str]]:
        """The events of a chunk of rows, as ``(row index, kind, text)`` in row
        order: what calling the detector on each row in turn returns."""
        if n == 0:
            return []
        out: list[tuple[int, int, str, str]] = []
        for order, (key, label) in enumerate(_SWITCHES):
            v = columns.get(key)
            if v is None:
                continue
            with np.errstate(invalid="ignore"):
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


class BesideSink:
    """What a writer beside the simulation (thread or process) shares: its sinks behind a FanoutSink
    ``fan``, and its own errors (``_errors``) reported after the sinks'."""

    fan: "FanoutSink"
    _errors: list[str]

    @property
    def sinks(self) -> list:
        return self.fan.sinks

    @property
    def errors(self) -> list[str]:
        return self.fan.errors + self._errors


class FanoutSink:
    """Several sinks behind one: an error in one is reported once and does not
    stop the others (nor the run)."""

    def __init__(self, sinks: Iterable[TelemetrySink]):
        self.sinks = list(sinks)
        self.errors: list[str] = []

    def _each(self, method: str, *args: Any, **kw: Any) -> None:
        for sink in list(self.sinks):
            try:
                fn = getattr(sink, method, None)
                if fn is None and method == "start_threads":
                    continue
                fn(*args, **kw)
            except Exception as exc:  # a broken output must not end the run
                self.errors.append(f"{type(sink).__name__}.{method}: {exc}")
                if method != "close":
                    self.sinks.remove(sink)
                    try:
                        sink.close()
                    except Exception:
                        pass

    def open(self, meta: Mapping[str, Any], threads: bool = True) -> None:
        """``threads=False``: open without starting the sinks' threads
        (worker.py starts them in the writer process: ``start_threads``)."""
        if threads:
            self._each("open", meta)
        else:
            self._each("open", meta, threads=False)

    def start_threads(self) -> None:
        self._each("start_threads")

    def write(self, sample: Mapping[str, float]) -> None:
        self._each("write", sample)

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples: ``write_columns`` of the sinks that have it, else
        ``write`` of each row."""
        rows = None
        for sink in list(self.sinks):
            try:
                wc = getattr(sink, "write_columns", None)
                if wc is not None:
                    wc(columns)
                else:
                    if rows is None:
                        rows = list(rows_of(columns))
                    for s in rows:
                        sink.write(s)
            except Exception as exc:  # a broken output must not end the run
                self.errors.append(f"{type(sink).__name__}.write_columns: {exc}")
                self.sinks.remove(sink)
                try:
                    sink.close()
                except Exception:
                    pass

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._each("event", t_s, kind, text)

    def close(self) -> None:
        self._each("close")
