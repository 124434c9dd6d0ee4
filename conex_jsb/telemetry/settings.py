"""Telemetry settings: the ``[telemetry.*]`` sections of the configuration (their values in
presets/telemetry.toml, merged by conex_jsb.config like every preset), checked by the one schema
(conex_jsb.schema) and overridden by whatever the run's configuration carries under ``telemetry``.
Each section is a frozen dataclass whose fields are the keys of its schema (``FIELDS``)."""
from __future__ import annotations

from dataclasses import make_dataclass
from typing import Any, Mapping

from ..config import preset_section
from ..errors import ConfigError
from ..schema import NONNEGATIVE, POSITIVE, Field, Range, check, check_table, flatten, unknown


class TelemetryConfigError(ConfigError):
    """A telemetry setting is missing, unknown or out of range."""


PORT_ID = Field("int", range=Range(1, 255))
COUNT = Field("int", range=Range(1, float("inf")))
SECONDS = Field("number", range=POSITIVE)
FIELDS = {
    "mavlink": {"target": Field("str"), "system_id": PORT_ID, "component_id": PORT_ID,
                "signing_key_file": Field("str"), "signing_link_id": Field("int", range=Range(0, 255)),
                "queue_depth": COUNT, "throttle_wall_clock": Field("bool"),
                "slack_threshold_lb": Field("number", range=NONNEGATIVE),
                "slack_statustext_interval_s": Field("number", range=NONNEGATIVE),
                "origin_lat_deg": Field("number", range=Range(-90.0, 90.0)),
                "origin_lon_deg": Field("number", range=Range(-180.0, 180.0)),
                "origin_alt_ft": Field("number"), "rates_hz": Field("table")},
    "mcap": {"flush_interval_s": SECONDS, "chunk_size_bytes": COUNT,
             "compression": Field("str", choices=("zstd", "lz4", "none")),
             "compression_level": Field("int", range=Range(-7, 22)),     # zstd's; lz4 uses 0..16
             "rate_hz": Field("number", range=NONNEGATIVE),              # 0: every recorded sample
             "scene_rate_hz": SECONDS},
    "monitor": {"listen": Field("str"), "stale_link_s": SECONDS, "hook_force_limit_g": SECONDS,
                "lco_amplitude_limit_deg": SECONDS, "lco_window_s": SECONDS, "refresh_hz": SECONDS},
    "writer": {"queue_chunks": COUNT, "close_timeout_s": SECONDS},   # feed.py's writer thread
}
RATE = Field("number", range=POSITIVE)      # each of mavlink.rates_hz, Hz
SECTIONS = {name: make_dataclass(f"{name.title()}Settings", list(FIELDS[name]), frozen=True) for name in FIELDS}
MavlinkSettings, McapSettings, MonitorSettings, WriterSettings = SECTIONS.values()
TelemetrySettings = make_dataclass("TelemetrySettings", list(FIELDS), frozen=True)


def load_settings(cfg: Any = None, overrides: Mapping[str, Any] | None = None) -> TelemetrySettings:
    """The telemetry settings of ``cfg`` (a Config, a mapping, or None: the presets') with ``overrides``
    (a tree in the schema of ``[telemetry]``)."""
    tree = preset_section("telemetry")
    known = flatten(tree, "telemetry.")
    ours = {} if cfg is None else cfg.get("telemetry", {}) if isinstance(cfg, Mapping) else cfg.section("telemetry")
    for dotted, v in [*flatten(ours, "telemetry.").items(), *flatten(overrides or {}, "telemetry.").items()]:
        if dotted not in known:
            raise unknown(dotted, v, known, cls=TelemetryConfigError)
        *path, key = dotted.split(".")[1:]
        node = tree
        for part in path:
            node = node[part]
        node[key] = v
    sec = {name: check_table(f"telemetry.{name}", tree[name], fields, cls=TelemetryConfigError, defaults=False)
           for name, fields in FIELDS.items()}
    sec["mavlink"]["rates_hz"] = {m: check(f"telemetry.mavlink.rates_hz.{m}", hz, RATE, cls=TelemetryConfigError)
                                  for m, hz in sec["mavlink"]["rates_hz"].items()}
    return TelemetrySettings(**{name: cls(**sec[name]) for name, cls in SECTIONS.items()})
