"""Telemetry settings: the ``[telemetry.*]`` sections of the configuration (their values in
presets/telemetry.toml, merged by conex_jsb.config like every preset), checked by the one schema
(conex_jsb.schema) and overridden by whatever the run's configuration carries under ``telemetry``."""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..config import preset_section
from ..errors import ConfigError
from ..schema import NONNEGATIVE, POSITIVE, Field, Range, check, check_table, error, flatten, unknown

MAVLINK_MESSAGES = (
    "HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "NAMED_VALUE_FLOAT",
    "CONEX_LOAD_STATE", "CONEX_HOOK_FORCES", "CONEX_CABLE_TENSIONS", "CONEX_CONTROLLERS",
)


class TelemetryConfigError(ConfigError):
    """A telemetry setting is missing, unknown or out of range."""


def preset_tree() -> dict[str, Any]:
    """The shipped telemetry preset (a fresh copy of the merged presets' ``[telemetry]``)."""
    return preset_section("telemetry")


def _merge(into: dict, new: Mapping, where: str, known: list[str]) -> None:
    for key, value in new.items():
        if key not in into:
            raise unknown(f"{where}{key}", value, known, cls=TelemetryConfigError)
        if isinstance(into[key], dict):
            if not isinstance(value, Mapping):
                raise error(f"{where}{key}", value, "must be a table", cls=TelemetryConfigError)
            _merge(into[key], value, f"{where}{key}.", known)
        else:
            into[key] = value


def _section_of(cfg: Any) -> Mapping[str, Any]:
    """The ``telemetry`` table of a run configuration: a mapping, an object with
    ``section(dotted)`` (conex_jsb.config.Config) or a ``telemetry`` attribute."""
    if cfg is None:
        return {}
    if isinstance(cfg, Mapping):
        return cfg.get("telemetry", cfg if "mavlink" in cfg or "mcap" in cfg else {})
    section = getattr(cfg, "section", None)
    if callable(section):
        try:
            return section("telemetry") or {}
        except (KeyError, ValueError, LookupError):
            return {}
    tel = getattr(cfg, "telemetry", None)
    if isinstance(tel, Mapping):
        return tel
    if tel is not None and hasattr(tel, "__dict__"):
        return vars(tel)
    return {}


@dataclass(frozen=True)
class MavlinkSettings:
    target: str
    system_id: int
    component_id: int
    signing_key_file: str
    signing_link_id: int
    queue_depth: int
    throttle_wall_clock: bool
    slack_threshold_lb: float
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_ft: float
    rates_hz: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class McapSettings:
    flush_interval_s: float
    chunk_size_bytes: int
    compression: str
    compression_level: int
    scene_rate_hz: float
    rate_hz: float


@dataclass(frozen=True)
class MonitorSettings:
    listen: str
    stale_link_s: float
    hook_force_limit_g: float
    lco_amplitude_limit_deg: float
    lco_window_s: float
    slack_threshold_lb: float
    refresh_hz: float


@dataclass(frozen=True)
class WriterSettings:
    """The writer thread (feed.py): chunks waiting for it at most, how long closing waits for it."""
    queue_chunks: int
    close_timeout_s: float


@dataclass(frozen=True)
class TelemetrySettings:
    mavlink: MavlinkSettings
    mcap: McapSettings
    monitor: MonitorSettings
    writer: WriterSettings


PORT_ID = Field("int", range=Range(1, 255))
COUNT = Field("int", range=Range(1, float("inf")))
SECONDS = Field("number", range=POSITIVE)
FIELDS = {
    "mavlink": {"target": Field("str"), "system_id": PORT_ID, "component_id": PORT_ID,
                "signing_key_file": Field("str"), "signing_link_id": Field("int", range=Range(0, 255)),
                "queue_depth": COUNT, "throttle_wall_clock": Field("bool"),
                "slack_threshold_lb": Field("number", range=NONNEGATIVE),
                "origin_lat_deg": Field("number", range=Range(-90.0, 90.0)),
                "origin_lon_deg": Field("number", range=Range(-180.0, 180.0)),
                "origin_alt_ft": Field("number"), "rates_hz": Field("table")},
    "mcap": {"flush_interval_s": SECONDS, "chunk_size_bytes": COUNT,
             "compression": Field("str", choices=("zstd", "lz4", "none")),
             "compression_level": Field("int", range=Range(-7, 22)),     # zstd's; lz4 uses 0..16
             "rate_hz": Field("number", range=NONNEGATIVE),              # 0: every recorded sample
             "scene_rate_hz": SECONDS},
    "monitor": {"listen": Field("str"), "stale_link_s": SECONDS, "hook_force_limit_g": SECONDS,
                "lco_amplitude_limit_deg": SECONDS, "lco_window_s": SECONDS,
                "slack_threshold_lb": Field("number", range=NONNEGATIVE), "refresh_hz": SECONDS},
    "writer": {"queue_chunks": COUNT, "close_timeout_s": SECONDS},
}
RATE = Field("number", range=POSITIVE)


def load_settings(cfg: Any = None, overrides: Mapping[str, Any] | None = None) -> TelemetrySettings:
    """The telemetry settings of ``cfg`` (a Config, a mapping, or None: the presets') with ``overrides``
    (a tree in the schema of ``[telemetry]``)."""
    tree = preset_tree()
    known = list(flatten(tree, "telemetry."))
    _merge(tree, _section_of(cfg), "telemetry.", known)
    if overrides:
        _merge(tree, copy.deepcopy(dict(overrides)), "telemetry.", known)
    sec = {name: check_table(f"telemetry.{name}", tree[name], fields, cls=TelemetryConfigError, defaults=False)
           for name, fields in FIELDS.items()}
    rates = {m: check(f"telemetry.mavlink.rates_hz.{m}", hz, RATE, cls=TelemetryConfigError)
             for m, hz in sec["mavlink"].pop("rates_hz").items()}
    return TelemetrySettings(
        writer=WriterSettings(**sec["writer"]),
        mavlink=MavlinkSettings(rates_hz=rates, **sec["mavlink"]),
        mcap=McapSettings(**sec["mcap"]),
        monitor=MonitorSettings(**sec["monitor"]),
    )
