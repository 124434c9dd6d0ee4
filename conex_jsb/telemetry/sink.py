"""The telemetry sink interface between the simulation and its outputs.

A run calls, in order::

    sink.open(meta)            # once: the run configuration (JSON-able mapping)
    sink.write(sample)         # at each recorded sample: MODEL.md column names -> float
    sink.event(t_s, kind, text)  # optional, any time: divergence, a controller switched ...
    sink.close()               # once; safe to call twice

``write`` must be cheap and must never block on I/O that another party
controls (a ground station, the network): implementations copy what they need
and return.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Protocol, runtime_checkable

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

#: Event kinds the sinks know (others pass through as "other").
EVENT_KINDS = ("controller", "slack", "divergence", "run", "other")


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


class FanoutSink:
    """Several sinks behind one: an error in one is reported once and does not
    stop the others (nor the run)."""

    def __init__(self, sinks: Iterable[TelemetrySink]):
        self.sinks = list(sinks)
        self.errors: list[str] = []

    def _each(self, method: str, *args: Any) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, method)(*args)
            except Exception as exc:  # a broken output must not end the run
                self.errors.append(f"{type(sink).__name__}.{method}: {exc}")
                if method != "close":
                    self.sinks.remove(sink)
                    try:
                        sink.close()
                    except Exception:
                        pass

    def open(self, meta: Mapping[str, Any]) -> None:
        self._each("open", meta)

    def write(self, sample: Mapping[str, float]) -> None:
        self._each("write", sample)

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._each("event", t_s, kind, text)

    def close(self) -> None:
        self._each("close")
