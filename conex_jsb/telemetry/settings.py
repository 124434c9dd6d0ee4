"""Telemetry settings: the [telemetry.*] sections of presets/telemetry.toml,
overridden by whatever the run's configuration carries under ``telemetry``."""
from __future__ import annotations

import copy
import functools
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Mapping

MAVLINK_MESSAGES = (
    "HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "NAMED_VALUE_FLOAT",
    "CONEX_LOAD_STATE", "CONEX_HOOK_FORCES", "CONEX_CABLE_TENSIONS", "CONEX_CONTROLLERS",
)


class TelemetryConfigError(ValueError):
    """A telemetry setting is missing, unknown or out of range."""


@functools.lru_cache(maxsize=1)
def _parsed_preset() -> dict[str, Any]:
    text = resources.files("conex_jsb.presets").joinpath("telemetry.toml").read_text()
    return tomllib.loads(text)["telemetry"]


def preset_tree() -> dict[str, Any]:
    """The shipped telemetry preset (a fresh copy; the file is parsed once per process)."""
    return copy.deepcopy(_parsed_preset())


def _merge(into: dict, new: Mapping, where: str) -> None:
    for key, value in new.items():
        if key not in into:
            raise TelemetryConfigError(
                f"unknown telemetry setting {where}{key}; known: {', '.join(sorted(into))}")
        if isinstance(into[key], dict):
            if not isinstance(value, Mapping):
                raise TelemetryConfigError(f"{where}{key} must be a table")
            _merge(into[key], value, f"{where}{key}.")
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


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise TelemetryConfigError(f"telemetry.{name} must be a positive number, got {value!r}")
    return float(value)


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


def load_settings(cfg: Any = None, overrides: Mapping[str, Any] | None = None) -> TelemetrySettings:
    tree = copy.deepcopy(preset_tree())
    _merge(tree, _section_of(cfg), "telemetry.")
    if overrides:
        _merge(tree, overrides, "telemetry.")
    mv, mc, mo, wr = dict(tree["mavlink"]), dict(tree["mcap"]), dict(tree["monitor"]), dict(tree["writer"])
    rates = dict(mv.pop("rates_hz"))
    for name, hz in rates.items():
        if name not in MAVLINK_MESSAGES:
            raise TelemetryConfigError(
                f"telemetry.mavlink.rates_hz.{name}: no such message; known: {', '.join(MAVLINK_MESSAGES)}")
        _positive(f"mavlink.rates_hz.{name}", hz)
    for key in ("system_id", "component_id"):
        if not isinstance(mv[key], int) or not 1 <= mv[key] <= 255:
            raise TelemetryConfigError(f"telemetry.mavlink.{key} must be an integer 1..255, got {mv[key]!r}")
    if not isinstance(mv["queue_depth"], int) or mv["queue_depth"] < 1:
        raise TelemetryConfigError(f"telemetry.mavlink.queue_depth must be a positive integer")
    if mc["compression"] not in ("zstd", "lz4", "none"):
        raise TelemetryConfigError(
            f"telemetry.mcap.compression must be zstd, lz4 or none, got {mc['compression']!r}")
    lvl = mc["compression_level"]
    if isinstance(lvl, bool) or not isinstance(lvl, int) or not -7 <= lvl <= 22:
        raise TelemetryConfigError(f"telemetry.mcap.compression_level must be an integer -7..22 "
                                   f"(zstd; lz4 uses 0..16), got {lvl!r}")
    for key in ("flush_interval_s", "scene_rate_hz"):
        _positive(f"mcap.{key}", mc[key])
    if isinstance(mc["rate_hz"], bool) or not isinstance(mc["rate_hz"], (int, float)) or mc["rate_hz"] < 0:
        raise TelemetryConfigError(
            f"telemetry.mcap.rate_hz must be 0 (every recorded sample) or a positive number, got {mc['rate_hz']!r}")
    mc["rate_hz"] = float(mc["rate_hz"])
    for key in ("stale_link_s", "hook_force_limit_g", "lco_amplitude_limit_deg", "lco_window_s", "refresh_hz"):
        _positive(f"monitor.{key}", mo[key])
    if isinstance(wr["queue_chunks"], bool) or not isinstance(wr["queue_chunks"], int) or wr["queue_chunks"] < 1:
        raise TelemetryConfigError(
            f"telemetry.writer.queue_chunks must be a positive integer, got {wr['queue_chunks']!r}")
    wr["close_timeout_s"] = _positive("writer.close_timeout_s", wr["close_timeout_s"])
    return TelemetrySettings(
        writer=WriterSettings(**wr),
        mavlink=MavlinkSettings(rates_hz={k: float(v) for k, v in rates.items()}, **mv),
        mcap=McapSettings(**mc),
        monitor=MonitorSettings(**mo),
    )
