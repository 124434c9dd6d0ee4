"""The air options of ``fly`` and ``sweep`` (argparse only, no simulation: the command line is built without
loading numba or JSBSim; conex_jsb.host.air applies them)."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

# [air] setting -> JSBSim's atmosphere/turb-type (FGWinds: 0 none, 3 Milspec, 4 Tustin)
TURBULENCE_TYPES = {"none": 0, "dryden": 3, "tustin": 4}
# turbulence severity by name -> MIL-F-8785C Fig. 7 probability-of-exceedance curve (JSBSim's index)
SEVERITY_NAMES = {"light": 3, "moderate": 4, "severe": 6}


def add_air_args(p) -> None:
    """The air options of ``fly`` and ``sweep`` (each sets one ``air.*`` key; defaults in presets/air.toml)."""
    g = p.add_argument_group("air", "the air the flight flies in (the aircraft and the load alike)")
    g.add_argument("--wind", type=float, default=None, metavar="KT", help="steady wind speed, kt")
    g.add_argument("--wind-from", type=float, default=None, metavar="DEG",
                   help="where the steady wind comes from, deg true (270: from the west)")
    g.add_argument("--turbulence", default=None, metavar="MODEL",
                   help=f"JSBSim's turbulence: {', '.join(TURBULENCE_TYPES)} (the Dryden spectrum of MIL-F-8785C "
                        "/ MIL-HDBK-1797; tustin: its Tustin-discretised filters)")
    g.add_argument("--turbulence-wind-20ft", type=float, default=None, metavar="KT",
                   help="wind 20 ft above ground, kt: the turbulence intensity below 1000 ft above ground "
                        "(MIL-F-8785C: light 15, moderate 30, severe 45)")
    g.add_argument("--turbulence-severity", default=None, metavar="N|NAME",
                   help="probability-of-exceedance curve 0-7 (MIL-F-8785C Fig. 7), or light, moderate, severe: the "
                        "intensity above 2000 ft above ground")
    g.add_argument("--seed", default=None, metavar="N", help="turbulence random seed (same seed, same flight)")
    g.add_argument("--gust", type=float, default=None, metavar="KT", help="a discrete 1-cosine gust's peak speed, kt")
    g.add_argument("--gust-from", type=float, default=None, metavar="DEG", help="where the gust comes from, deg true")
    g.add_argument("--gust-from-above", type=float, default=None, metavar="DEG",
                   help="how far above the horizon the gust comes from, deg (90: a down-gust)")
    g.add_argument("--gust-start", type=float, default=None, metavar="S", help="when the gust starts, s of flight")
    g.add_argument("--gust-rise", type=float, default=None, metavar="S", help="the gust's rise (and decay) time, s")
    g.add_argument("--gust-hold", type=float, default=None, metavar="S", help="how long the gust holds its peak, s")


_OPTION_KEYS = {"wind": "wind_speed_kt", "wind_from": "wind_from_deg", "turbulence": "turbulence",
                "turbulence_wind_20ft": "turbulence_wind_at_20ft_kt", "turbulence_severity": "turbulence_severity",
                "seed": "seed", "gust": "gust_speed_kt", "gust_from": "gust_from_deg",
                "gust_from_above": "gust_from_above_deg", "gust_start": "gust_start_s", "gust_rise": "gust_rise_s",
                "gust_hold": "gust_hold_s"}


def air_overrides(args) -> dict[str, Any]:
    """The ``air.*`` overrides the options of :func:`add_air_args` give (ConfigError naming a bad one)."""
    out: dict[str, Any] = {}
    for option, key in _OPTION_KEYS.items():
        v = getattr(args, option, None)
        if v is None:
            continue
        flag = "--" + option.replace("_", "-")
        if option == "turbulence_severity":
            v = SEVERITY_NAMES.get(v, v)
        if option in ("turbulence_severity", "seed") and isinstance(v, str):
            try:
                v = int(v)
            except ValueError:
                allowed = "an integer 1 .. 7 or " + ", ".join(SEVERITY_NAMES) if option != "seed" else "an integer"
                raise ConfigError(f"{flag} {v!r} is not allowed; allowed: {allowed}") from None
        if option == "turbulence" and v not in TURBULENCE_TYPES:
            raise ConfigError(f"{flag} {v!r} is not a turbulence model; allowed: {', '.join(TURBULENCE_TYPES)}")
        out[f"air.{key}"] = v
    return out
