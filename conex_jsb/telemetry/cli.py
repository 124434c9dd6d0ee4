"""Command-line pieces of the telemetry, for conex_jsb/cli.py to wire in: ``add_telemetry_args`` (``--mavlink``,
``--mcap``, ``--realtime``, ``--foxglove`` ... on ``tunnel``, ``fly`` and ``sweep``), ``telemetry_session`` (the
outputs they ask for, around one run), ``add_monitor_parser`` (``conex-jsb monitor``) and ``add_log_parser``
(``conex-jsb log``); each subcommand sets ``func`` (``args.func(args) -> int``)."""
from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping

if TYPE_CHECKING:
    from .feed import Feeder

from .settings import TelemetryConfigError, load_settings

DEFAULT_TARGET = "udpout:127.0.0.1:14550"
DEFAULT_LIVE = "127.0.0.1:8765"


def add_telemetry_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("telemetry")
    g.add_argument("--mavlink", metavar="URL", nargs="?", const=DEFAULT_TARGET, default=None,
                   help=f"stream MAVLink 2 to URL (pymavlink form; default {DEFAULT_TARGET}); a ground station "
                        "can read and set the controllers' parameters (with --realtime)")
    g.add_argument("--mavlink-signing-key", metavar="FILE", default=None,
                   help="sign MAVLink with the 32-byte key in FILE (raw or 64 hex digits)")
    g.add_argument("--mcap", metavar="FILE", default=None, help="log the run to FILE (MCAP, for Foxglove)")
    g.add_argument("--realtime", metavar="FACTOR", type=float, default=None,
                   help="pace every live output (MAVLink, Foxglove, a flight's FlightGear stream) at FACTOR x real "
                        "time (1 = real time), to watch a run live")
    g.add_argument("--origin", metavar="LAT,LON,ALT_FT", type=parse_origin, default=None,
                   help="where the run takes place: latitude and longitude (deg) and altitude above mean sea "
                        "level (ft). A flight starts there (JSBSim, FlightGear, GLOBAL_POSITION_INT, the Map "
                        "panel; ALT_FT is home, for relative altitudes); a tunnel run's load hangs there. "
                        "Default: [telemetry.mavlink] origin_* (Moffett Federal Airfield)")
    g.add_argument("--foxglove", metavar="HOST:PORT", nargs="?", const=DEFAULT_LIVE, default=None,
                   help=f"with --realtime: serve the log's channels live to the Foxglove app (WebSocket, "
                        f"default {DEFAULT_LIVE})")


def parse_origin(text: str) -> tuple[float, float, float]:
    """``LAT,LON,ALT_FT`` for ``--origin``, checked by the settings' schema (one line naming what is allowed)."""
    import math

    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
        if not math.isfinite(alt):
            raise ValueError
        load_settings(overrides=_origin_tree((lat, lon, alt)))
    except (ValueError, TelemetryConfigError) as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LAT,LON,ALT_FT: latitude -90..90 deg, longitude "
                                         f"-180..180 deg, a finite altitude in ft (e.g. 37.4161,-122.0492,32)"
                                         + (f" ({exc})" if isinstance(exc, TelemetryConfigError) else "")) from None
    return lat, lon, alt


def _origin_tree(origin: tuple[float, float, float] | None) -> dict:
    if origin is None:
        return {}
    return {"mavlink": dict(zip(("origin_lat_deg", "origin_lon_deg", "origin_alt_ft"), origin))}


def run_origin(args: argparse.Namespace, cfg: Any = None) -> tuple[float, float, float]:
    """(latitude deg, longitude deg, altitude ft) of the run: ``--origin``, else the configuration's
    ``[telemetry.mavlink]`` origin."""
    s = load_settings(cfg, _origin_tree(getattr(args, "origin", None))).mavlink
    return s.origin_lat_deg, s.origin_lon_deg, s.origin_alt_ft


def mcap_path(mcap: str | Path, suffix: str | None = None) -> Path:
    """The MCAP file of one run for ``--mcap FILE``: ``suffix`` (e.g. "_60kt" in a sweep) before its extension."""
    path = Path(mcap)
    return path.with_name(path.stem + (suffix or "") + path.suffix)


def sinks_from_args(args: argparse.Namespace, cfg: Any = None, suffix: str | None = None,
                    settings: Any = None) -> list:
    """The telemetry sinks ``args`` asks for, configured from ``cfg``'s ``telemetry`` section (the presets'
    when absent). ``suffix`` (e.g. "_60kt" in a sweep) is inserted before the MCAP file's extension."""
    settings = settings or load_settings(cfg)
    from ..outfile import check_output

    sinks: list = []
    mcap, live = getattr(args, "mcap", None), getattr(args, "foxglove", None)
    if live and not getattr(args, "realtime", None):
        raise ValueError(f"--foxglove {live} needs --realtime FACTOR: an unpaced run is over before a viewer sees it")
    if mcap or live:
        from .mcap.writer import McapSink  # imported on use: a run without telemetry loads neither
        path = None
        if mcap:
            path = mcap_path(mcap, suffix)
            check_output(path, "--mcap")          # a missing folder is an error, never created
        if live:
            from .mcap.foxglove import LiveServer, parse_address
            parse_address(live)
            live = LiveServer(live)
            print(f"serving the run live for Foxglove at ws://{live.address}", file=sys.stderr, flush=True)
        m = settings.mavlink
        sinks.append(McapSink(path, settings.mcap, slack_threshold_lb=m.slack_threshold_lb, live=live,
                              origin=(m.origin_lat_deg, m.origin_lon_deg, m.origin_alt_ft)))
    if getattr(args, "mavlink", None):
        from .mavlink.streamer import MavlinkSink
        sinks.append(MavlinkSink(args.mavlink, settings.mavlink,
                                 signing_key_file=getattr(args, "mavlink_signing_key", None)))
    return sinks


class TelemetryError(ValueError):
    """A telemetry option is unusable (bad URL, key file, setting); raised before the run starts."""


@contextlib.contextmanager
def telemetry_session(args: argparse.Namespace, cfg: Any, meta: Mapping[str, Any] | None = None,
                      suffix: str | None = None) -> Iterator["Feeder | None"]:
    """The telemetry of one run (a feed.Feeder: ``tel.chunk(t_s, outputs)`` after each simulated chunk,
    ``tel.event(t_s, kind, text)``), or None when no telemetry option was given. The outputs are closed
    however the block ends, so a diverged run keeps what was recorded. Bad options raise TelemetryError."""
    if getattr(args, "flightgear", None) and not getattr(args, "realtime", None):
        print(f"warning: --flightgear without --realtime: FlightGear receives the flight as fast as it is computed "
              f"(many times real time); add --realtime 1 to watch it", file=sys.stderr)
    if not (getattr(args, "mcap", None) or getattr(args, "mavlink", None) or getattr(args, "foxglove", None)
            or getattr(args, "realtime", None)):
        yield None              # no telemetry asked for: its writers are neither imported nor set up
        return
    from .feed import Feeder

    try:
        settings = load_settings(cfg, _origin_tree(getattr(args, "origin", None)))
        sinks = sinks_from_args(args, cfg, suffix, settings)
        feeder = Feeder(sinks, realtime_factor=getattr(args, "realtime", None), writer=settings.writer)
        feeder.open(dict(meta or {}))
    except (TelemetryConfigError, ValueError, OSError, RuntimeError) as exc:   # SigningKeyError is a ValueError
        raise TelemetryError(str(exc)) from exc
    if getattr(args, "mavlink", None) and getattr(args, "realtime", None) is None:
        print("warning: --mavlink without --realtime: the run is not paced, so a ground station receives the "
              "messages in bursts as fast as the simulation makes them (one set per simulated chunk of a tunnel "
              "run) and cannot set parameters; add --realtime 1 to watch it live", file=sys.stderr)
    try:
        yield feeder
    except BaseException as exc:
        t = getattr(exc, "t_s", None)
        if isinstance(t, (int, float)):
            feeder.event(float(t), "divergence", str(exc)[:200])
        raise
    finally:
        feeder.close()
        for e in feeder.errors:
            print(f"telemetry: {e}", file=sys.stderr)


def _guarded(command: str, fn) -> Any:
    """``args.func`` that runs ``fn(args)`` and turns a bad input (OSError, ValueError) into one line, exit 2."""
    def run(args) -> int:
        try:
            return fn(args)
        except (OSError, ValueError) as exc:
            print(f"conex-jsb {command}: error: {exc}", file=sys.stderr)
            return 2
    return run


def add_monitor_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("monitor", help="ground-station monitor: live table, alarms, MCAP recording",
                              description="Receive a run's MAVLink stream, show it live, raise alarms.")
    p.add_argument("--listen", metavar="URL", default=None,
                   help="where to receive (pymavlink form; default udpin:127.0.0.1:14550)")
    p.add_argument("--mcap", metavar="FILE", default=None, help="record what arrives to FILE (MCAP)")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--no-table", action="store_true", help="no live table (print a summary at the end)")
    p.add_argument("--signing-key", metavar="FILE", default=None,
                   help="accept only MAVLink signed with the key in FILE")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="partial configuration whose [telemetry.monitor] values (alarm thresholds, table rate; the "
                        "slack threshold: [telemetry.mavlink]) "
                        "override the preset's")
    p.set_defaults(func=_guarded("monitor", _monitor))
    return p


def _monitor(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..outfile import check_output
    from .mavlink.streamer import read_signing_key
    from .monitor import GroundMonitor

    if args.mcap:
        check_output(args.mcap, "--mcap")
    cfg = load_config(config_file=args.config) if args.config else None
    key = read_signing_key(args.signing_key) if args.signing_key else None
    settings = load_settings(cfg)
    mon = GroundMonitor(settings.monitor, mcap_path=args.mcap, signing_key=key,
                        slack_threshold_lb=settings.mavlink.slack_threshold_lb)
    mon.run(args.listen, duration_s=args.duration_s, show=not args.no_table)
    print(f"{mon.receiver.stats.summary()}; per message: {dict(mon.receiver.stats.per_message)}")
    alarms = mon.alarms()
    if alarms:
        print("alarms at the end: " + "; ".join(alarms))
    return 0


def add_log_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("log", help="MCAP logs: recover a truncated one, export to CSV, summarise")
    sub = p.add_subparsers(dest="log_command", required=True)
    for name, fn, what, args in (
            ("recover", _log_recover, "salvage every complete record of a damaged log", ("broken", "fixed")),
            ("export", _log_export, "a log as the measured-run CSV + TOML sidecar (docs/model.md)", ("log",)),
            ("info", _log_info, "channels and message counts; says where a log is damaged", ("log",))):
        q = sub.add_parser(name, help=what)
        for a in args:
            q.add_argument(a)
        if name == "export":
            q.add_argument("--out", required=True, metavar="CSV")
            q.add_argument("--description", default=None)
            from ..outfile import add_force_arg
            add_force_arg(q)
        q.set_defaults(func=_guarded(f"log {name}", fn))
    return p


def _log_recover(args) -> int:
    from .mcap.reader import recover

    rep = recover(args.broken, args.fixed)         # not a log at all: McapLogError, a ValueError
    print(f"{args.fixed}: {rep.messages} messages on {rep.channels} channels recovered"
          + (f"; {rep.dropped_bytes} bytes dropped ({rep.problem})" if rep.problem else "; the log was intact"))
    return 0


def _log_export(args) -> int:
    from ..outfile import check_run_output
    from .mcap.export import export

    check_run_output(args.out, args.force)
    out = export(args.log, args.out, args.description)
    print(f"{args.out}: {out['rows']} rows, columns {','.join(out['columns'])}; sidecar {out['sidecar']}")
    if out["problem"]:
        print(f"warning: {out['problem']}", file=sys.stderr)
    return 0


def _log_info(args) -> int:
    from .mcap.reader import load_log

    c = load_log(args.log)
    for cid, ch in sorted(c.channels.items()):
        sch = c.schemas.get(ch.schema_id)
        print(f"{ch.topic:28s} {sch.name if sch else '-':28s} {c.count(ch.topic):8d}")
    print("complete" if c.complete else f"DAMAGED: {c.problem}")
    return 0 if c.complete else 1
