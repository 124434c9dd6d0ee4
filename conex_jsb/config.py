"""Typed configuration: TOML presets with unit-suffixed keys, overrides and validation.

The schema is that of the reference model documented in docs/model.md (same sections and keys, units in the key
names). The effective configuration merges (1) the shared preset files in ``conex_jsb/presets/``
(``defaults.toml``, ``tunnel.toml``, ...), (2) the chosen load preset (``conex-2k.toml`` ...) as ``[load]``,
(3) a partial user file (``--config FILE.toml``), (4) dotted-key overrides (``{"rig.cable_length_ft": 15.0}``).

The merged defaults *are* the schema: a key they lack is unknown; a value must have the type and shape of the
default (conex_jsb.schema checks it); bounds come from ``_BOUNDS`` and the unit suffix. No I/O at import.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from . import schema
from .errors import ConfigError  # noqa: F401  (re-exported: the expected failures live in errors.py)
from .schema import INF, NONNEGATIVE, POSITIVE, Field, Range, Rule

LOAD_PRESETS = ("conex-2k", "conex-4k", "conex-2k-reference", "conex-4k-reference")
DEFAULT_LOAD = LOAD_PRESETS[0]
_LOAD_PRESET_PREFIX = "conex-"
# A "<load>-reference" preset is the load with the values as they were before the calibration of the shared
# aerodynamic and cable estimates (docs/model.md: "the uncalibrated reference values stay available"): its own
# ``<load>-reference.toml`` (the load section) over the shared ``conex-reference-model.toml``.
REFERENCE_SUFFIX = "-reference"
REFERENCE_MODEL_FILE = "conex-reference-model.toml"

# (section.key) -> (low, high, low_inclusive, high_inclusive); keys absent here use the suffix rules.
_BOUNDS: dict[str, tuple[float, float, bool, bool]] = {
    "environment.rho_slug_ft3": (0.0, 0.01, False, True),
    "environment.g_ft_s2": (0.0, 100.0, False, True),
    "box.lift_points_ft": (-20.0, 20.0, True, True),
    "load.cg_below_centre_ft": (-3.0, 3.0, True, True),
    "rig.rear_hook_raise_in": (-120.0, 120.0, True, True),
    "rig.cable_length_offset_ft": (-5.0, 5.0, True, True),
    "cable.hysteresis_half_width": (0.0, 1.0, True, False),
    "cable.bouc_wen_n": (1.0, 10.0, True, True),
    "cable.bouc_wen_beta": (0.0, 1.0, True, True),
    "cable.bouc_wen_gamma": (-1.0, 1.0, True, True),
    "cable.curve_exponent": (1.0, 4.0, True, True),          # docs/model.md: monotone and stiffening with strain
    "cable.curve_toe_tension_lb": (0.0, 2000.0, False, True),  # the soft toe ends below the trim tensions
    "cable.curve_toe_strain_pct": (0.0, 5.0, True, True),    # 5 % of a 16 ft leg: 0.8 ft of added stretch
    "aero.cd_x": (0.8, 2.5, True, True),                     # docs/model.md bounds of the drag coefficients
    "aero.cd_y": (0.8, 2.5, True, True),
    "aero.cd_z": (0.8, 2.5, True, True),
    "aero.side_force_slope_per_rad": (-2.0, 0.0, True, True),  # docs/model.md: CY_beta in [-2, 0] per rad
    "aero.unsteady_yaw.a2_s2_per_deg": (-INF, INF, False, False),
    "aero.unsteady_yaw.a1_s_per_deg": (-INF, INF, False, False),
    "aero.unsteady_yaw.a0_per_deg": (-INF, INF, False, False),
    "aero.unsteady_yaw.b0": (1.0, 1.0, True, True),
    "aero.unsteady_yaw.model_scale_n": (1.0, 100.0, True, True),
    "aero.unsteady_yaw.increment_max_fraction": (0.0, 1.0, False, True),  # docs/model.md: within the static curve's range
    "sim.dt_s": (1e-5, 0.1, True, True),
    "sim.sample_rate_hz": (0.0, 10000.0, False, True),
    "sim.tumble_yaw_deg": (0.0, 180.0, False, True),
    "air.wind_from_deg": (-360.0, 360.0, True, True),
    "air.gust_from_deg": (-360.0, 360.0, True, True),
    "air.gust_from_above_deg": (-90.0, 90.0, True, True),
    "air.turbulence_severity": (0, 7, True, True),   # JSBSim's MIL-F-8785C Fig. 7 curves 1..7 (0: off)
    "air.seed": (0, 2 ** 31 - 1, True, True),        # JSBSim's seed, a non-negative int
}
# Suffixes of quantities that can never be negative (lengths, weights, times, areas, inertias, rates, stiffness).
_NONNEGATIVE_SUFFIXES = ("_ft", "_in", "_lb", "_s", "_ft2", "_slug_ft2", "_slug_ft3", "_kt", "_hz",
                         "_lb_ft", "_lb_s_ft", "_ft_s", "_rad_s", "_radps", "_fps", "_pct", "_rpm", "_s2")
_STRICTLY_POSITIVE = ("box.length_ft", "box.width_ft", "box.height_ft", "load.weight_lb", "load.inertia_slug_ft2", "rig.hook_separation_in",
                      "rig.cable_length_ft", "cable.linear_stiffness_lb_ft", "cable.bouc_wen_yield_strain_pct",
                      "cable.curve_tension_at_ref_lb", "cable.curve_reference_strain_pct",
                      "aero.unsteady_yaw.v_ref_kt", "aero.unsteady_yaw.b2_s2", "aero.unsteady_yaw.b1_s",
                      "aero.unsteady_yaw.min_airspeed_kt", "actuator.fwd_hook.time_constant_s")
CHOICES: dict[str, tuple[str, ...]] = {
    "cable.model": ("linear", "table", "hysteretic"),
    "aero.model": ("static", "unsteady"),
    "aero.unsteady_yaw.scaling": ("consistent", "printed"),
    "aero.unsteady_yaw.time_base": ("full-scale", "model-scale"),
    "aero.unsteady_yaw.law": ("linear", "saturated"),
    "aero.unsteady_yaw.filter_input": ("sideslip", "static-shape"),
    "cable.curve": ("table", "power", "power-toe"),
    "air.turbulence": ("none", "dryden", "tustin"),   # conex_jsb.host.air_options.TURBULENCE_TYPES
}
# docs/model.md: the plausible reference dimensions of the yaw moment bound S_ref l_ref (ft^3).
YAW_REFERENCE_PRODUCT_FT3 = (216.0, 384.0)
# The cable table's columns: at least 2 points, strain strictly increasing, tension non-decreasing.
TABLE_ORDER = {"cable.table_strain_pct": "increasing", "cable.table_tension_lb": "nondecreasing"}
_ORIGIN = Field("number", range=Range(0.0, 0.0), note="the cable table starts at (0 %, 0 lb)")
# Rules across keys, checked on every configuration (conex_jsb.schema.Rule).
RULES = (
    Rule("len(cable.table_tension_lb) - len(cable.table_strain_pct)",
         ("cable.table_strain_pct", "cable.table_tension_lb"), lambda s, t: len(t) - len(s),
         Field("int", range=Range(0.0, 0.0), note="one tension per strain point")),
    Rule("cable.table_strain_pct[0]", ("cable.table_strain_pct",), lambda s: s[0], _ORIGIN),
    Rule("cable.table_tension_lb[0]", ("cable.table_tension_lb",), lambda t: t[0], _ORIGIN),
    Rule("aero.s_ref_ft2 * aero.l_ref_ft", ("aero.s_ref_ft2", "aero.l_ref_ft"), lambda s, l: s * l,
         Field("number", range=Range(YAW_REFERENCE_PRODUCT_FT3[0] * (1 - 1e-9), YAW_REFERENCE_PRODUCT_FT3[1] * (1 + 1e-9)),
               note="ft^3; docs/model.md, yaw-moment reference dimensions")),
    Rule("cable.bouc_wen_beta + cable.bouc_wen_gamma", ("cable.bouc_wen_beta", "cable.bouc_wen_gamma"),
         lambda b, g: b + g, Field("number", range=POSITIVE, note="a bounded hysteresis loop")),
)


# ----------------------------------------------------------------------------------------------------------
# Typed views of the sections the physics core uses.
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Environment:
    rho_slug_ft3: float
    g_ft_s2: float


@dataclass(frozen=True)
class Box:
    length_ft: float
    width_ft: float
    height_ft: float
    lift_points_ft: np.ndarray  # (4, 3), from the box centre, L frame, cables 1..4


@dataclass(frozen=True)
class Load:
    weight_lb: float
    cg_below_centre_ft: float
    inertia_slug_ft2: np.ndarray  # (Ixx, Iyy, Izz) about the c.g., L frame


@dataclass(frozen=True)
class Rig:
    hook_separation_in: float
    rear_hook_raise_in: float
    cable_length_ft: float
    cable_length_offset_ft: np.ndarray  # (4,)


@dataclass(frozen=True)
class Cable:
    model: tuple[str, str, str, str]  # per cable 1..4
    damping_lb_s_ft: float
    linear_stiffness_lb_ft: float
    table_strain_pct: np.ndarray
    table_tension_lb: np.ndarray
    hysteresis_half_width: float
    bouc_wen_yield_strain_pct: float
    bouc_wen_n: float
    bouc_wen_beta: float
    bouc_wen_gamma: float
    curve: str                  # "table": the points as given; "power" / "power-toe": the points derived from the family


@dataclass(frozen=True)
class UnsteadyYaw:
    v_ref_kt: float
    a2_s2_per_deg: float
    a1_s_per_deg: float
    a0_per_deg: float
    b2_s2: float
    b1_s: float
    b0: float
    min_airspeed_kt: float
    scaling: str                 # eq. (5): "consistent" (a_k, b_k (V_ref/V)^k) or "printed" ((a2 V_ref/V)^2 ...)
    time_base: str               # Table 1's seconds: "full-scale" or "model-scale" (docs/model.md, "Time base of Table 1")
    model_scale_n: float         # the tunnel model's Froude scale N (model-scale time base: times sqrt(N) longer)
    law: str                     # the increment at large amplitude: "linear" (eqs. 4-5) or "saturated"
    filter_input: str            # the filter's input: "sideslip" (beta, deg) or "static-shape" (Cn_static / a0, deg)
    increment_max_fraction: float  # law "saturated": dCn_max over the static curve's peak a0/2 per rad


@dataclass(frozen=True)
class Aero:
    model: str
    enabled: bool
    area_x_ft2: float
    area_y_ft2: float
    area_z_ft2: float
    cd_x: float
    cd_y: float
    cd_z: float
    s_ref_ft2: float
    l_ref_ft: float
    rate_damping_roll_per_rad: float
    rate_damping_pitch_per_rad: float
    rate_damping_yaw_per_rad: float
    side_force_slope_per_rad: float
    unsteady_yaw: UnsteadyYaw


@dataclass(frozen=True)
class HookActuator:
    time_constant_s: float
    travel_limit_ft: float
    rate_limit_ft_s: float


@dataclass(frozen=True)
class SimSettings:
    dt_s: float
    sample_rate_hz: float
    max_distance_ft: float
    max_rate_radps: float
    max_speed_fps: float
    tumble_yaw_deg: float        # a tunnel run is marked "tumbled" beyond this yaw from trim


@dataclass(frozen=True)
class Config:
    """The effective configuration: typed views plus the validated tree (``tree``) in the preset schema."""

    load_name: str
    environment: Environment
    box: Box
    load: Load
    rig: Rig
    cable: Cable
    aero: Aero
    fwd_hook_actuator: HookActuator
    sim: SimSettings
    tree: Mapping[str, Any]

    def section(self, dotted: str) -> dict[str, Any]:
        """A copy of any section of the tree by dotted name, e.g. ``controllers.ach_lagged_roll``."""
        return _section(self.tree, dotted)

    def value(self, dotted: str) -> Any:
        """One value of the tree by dotted key, e.g. ``aero.cd_x``."""
        parent, _, key = dotted.rpartition(".")
        node = self.section(parent) if parent else dict(self.tree)
        if key not in node:
            raise ConfigError(f"config key '{dotted}' does not exist")
        return node[key]

    def to_dict(self) -> dict[str, Any]:
        """The effective configuration in the reference model's schema (plain python types; docs/model.md)."""
        return copy.deepcopy(dict(self.tree))

    def replace(self, overrides: Mapping[str, Any]) -> "Config":
        """A new configuration with dotted-key overrides applied and validated."""
        tree = copy.deepcopy(dict(self.tree))
        _apply_overrides(tree, _defaults_tree(self.load_name), overrides, source="override")
        _derive(tree, set(schema.flatten(_nest(overrides))), source="override")
        return _build(self.load_name, tree)


# ----------------------------------------------------------------------------------------------------------
def _read_preset(name: str) -> dict[str, Any]:
    text = resources.files("conex_jsb.presets").joinpath(name).read_text(encoding="utf-8")
    return tomllib.loads(text)


def preset_files() -> list[str]:
    """Names of the shared preset files (all but the load presets), in merge order."""
    names = sorted(p.name for p in resources.files("conex_jsb.presets").iterdir()
                   if p.name.endswith(".toml") and not p.name.startswith(_LOAD_PRESET_PREFIX))
    names.remove("defaults.toml")
    return ["defaults.toml", *names]


@functools.lru_cache(maxsize=1)
def _shared_presets() -> dict[str, Any]:
    """The shared preset files merged (parsed once per process; callers copy)."""
    tree: dict[str, Any] = {}
    for name in preset_files():
        _deep_merge(tree, _read_preset(name))
    return tree


def preset_section(dotted: str) -> dict[str, Any]:
    """A copy of a section of the shared presets, e.g. ``telemetry`` (the values before any user file)."""
    return _section(_shared_presets(), dotted)


def _section(tree: Mapping[str, Any], dotted: str) -> dict[str, Any]:
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(f"config section '{dotted}' does not exist")
        node = node[part]
    return copy.deepcopy(dict(node))


def _defaults_tree(load_name: str) -> dict[str, Any]:
    if load_name not in LOAD_PRESETS:
        raise ConfigError(f"load preset '{load_name}' is unknown; allowed: {', '.join(LOAD_PRESETS)}")
    tree: dict[str, Any] = copy.deepcopy(_shared_presets())
    if load_name.endswith(REFERENCE_SUFFIX):
        _deep_merge(tree, _read_preset(REFERENCE_MODEL_FILE))
    tree["load"] = _load_section(load_name, tree)
    return tree


def _load_section(load_name: str, tree: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[load]`` section of a load preset. A preset with a ``[ballast]`` table is the container of another
    load preset (``ballast.of``) with ballast added: its c.g. and inertia are derived by :func:`ballasted_load`
    from that preset's, so they follow it (the ballast weighs the difference of the two weights)."""
    preset = _read_preset(f"{load_name}.toml")
    load = dict(preset["load"])
    b = preset.get("ballast")
    if b is None:
        return load
    base = _read_preset(f"{b['of']}.toml")["load"]
    ballast_lb = load["weight_lb"] - base["weight_lb"]
    box = tree["box"]
    if not (ballast_lb > 0.0 and 0.0 < b["thickness_ft"] <= box["height_ft"]):
        raise ConfigError(f"load preset '{load_name}': ballast of {ballast_lb:g} lb, 'ballast.thickness_ft' = "
                          f"{b['thickness_ft']!r}; allowed: a positive weight and a thickness in (0, "
                          f"{box['height_ft']:g}] ft")
    load.update(ballasted_load(base, ballast_lb, b["thickness_ft"], box["length_ft"], box["width_ft"],
                               box["height_ft"], tree["environment"]["g_ft_s2"]))
    return load


def ballasted_load(base: Mapping[str, Any], ballast_lb: float, thickness_ft: float, length_ft: float,
                   width_ft: float, height_ft: float, g_ft_s2: float) -> dict[str, Any]:
    """Weight, c.g. and inertia of a container (``base``: ``weight_lb``, ``cg_below_centre_ft``, principal
    ``inertia_slug_ft2`` about its c.g., L frame) with a uniform ballast slab ``thickness_ft`` thick covering
    its ``length_ft`` x ``width_ft`` floor at the bottom face (``height_ft / 2`` below the box centre).

    The new c.g. is the weighted mean of the two on the z_L axis; each inertia is moved to it by the parallel-axis
    shift (``m d^2`` about x and y, none about z: both c.g.s lie on the centre line); the slab adds
    ``m (a^2 + b^2) / 12`` about its own centre. Units: lb, ft, slug ft^2."""
    m0, mb = base["weight_lb"] / g_ft_s2, ballast_lb / g_ft_s2
    z0 = base["cg_below_centre_ft"]
    zb = 0.5 * (height_ft - thickness_ft)
    zc = (m0 * z0 + mb * zb) / (m0 + mb)
    shift = m0 * (z0 - zc) ** 2 + mb * (zb - zc) ** 2
    ixx, iyy, izz = base["inertia_slug_ft2"]
    h2 = thickness_ft ** 2
    return {"weight_lb": base["weight_lb"] + ballast_lb, "cg_below_centre_ft": zc,
            "inertia_slug_ft2": [ixx + mb * (width_ft ** 2 + h2) / 12.0 + shift,
                                 iyy + mb * (length_ft ** 2 + h2) / 12.0 + shift,
                                 izz + mb * (length_ft ** 2 + width_ft ** 2) / 12.0]}


def power_curve_tension_lb(strain_pct, tension_at_ref_lb: float, reference_strain_pct: float,
                           exponent: float) -> list[float]:
    """The stiffening cable curve family ``T = T_ref (eps / eps_ref)^n`` (n >= 1: monotone, stiffening; docs/model.md
    "Cables") at the strains ``strain_pct`` (%), in lb. n = 1 is a linear spring; the reference table of
    the reference model (docs/model.md) is this family with T_ref = 652 lb at 3 %, n = 1.5."""
    return [float(tension_at_ref_lb * (max(e, 0.0) / reference_strain_pct) ** exponent) for e in strain_pct]


TOE_POINTS = 16   # points of the soft toe in the derived table (denser toward its end, where it turns stiff)


def power_toe_curve_points(base_strain_pct, tension_at_ref_lb: float, reference_strain_pct: float, exponent: float,
                           toe_tension_lb: float, toe_strain_pct: float) -> tuple[list[float], list[float]]:
    """(strain %, tension lb) points of the power family with a soft toe: below ``toe_tension_lb`` the curve is
    ``T_toe (eps / eps_j)^n_toe``, above it the power curve ``T_ref ((eps - d) / eps_ref)^n`` moved by the toe
    strain ``d`` = ``toe_strain_pct``. Slope and tension are continuous at the join ``eps_j = e_p + d`` (``e_p``
    the power curve's strain at ``T_toe``) when ``n_toe = n (1 + d / e_p)``; with ``n_toe >= n >= 1`` the curve is
    monotone and stiffens everywhere (docs/model.md "Cables"). Above the toe the slope at a given tension is the power
    curve's, so cables whose trim tensions lie above ``T_toe`` keep their trim slope; ``d`` is the stretch the toe
    adds between slack and those tensions. ``d = 0`` is the power curve. The power branch is sampled at the
    strains ``base_strain_pct`` above ``e_p`` (moved by ``d``), the toe at ``TOE_POINTS`` points."""
    e_p = reference_strain_pct * (toe_tension_lb / tension_at_ref_lb) ** (1.0 / exponent)
    n_toe = exponent * (1.0 + toe_strain_pct / e_p)
    e_j = e_p + toe_strain_pct
    u = [1.0 - (1.0 - k / TOE_POINTS) ** 2 for k in range(TOE_POINTS + 1)]
    upper = [float(e) for e in base_strain_pct if e > e_p * (1.0 + 1e-9)]
    strain = [e_j * x for x in u] + [e + toe_strain_pct for e in upper]
    tension = [toe_tension_lb * x ** n_toe for x in u] + power_curve_tension_lb(upper, tension_at_ref_lb,
                                                                                 reference_strain_pct, exponent)
    return strain, tension


def _derive(tree: dict[str, Any], explicit: set[str], source: str) -> None:
    """Values the configuration derives from others, written into the tree so that it shows the effective model
    in docs/model.md's terms: with ``cable.curve = "power"`` the table's tensions come from the curve's parameters,
    with ``"power-toe"`` its strains and tensions (:func:`power_toe_curve_points`). Points given without naming
    the curve make it ``table`` (the points as given); tensions given beside an explicit ``cable.curve = "power"``
    must agree with it, and any point beside an explicit ``"power-toe"`` is an error naming the key."""
    c = tree["cable"]
    if c.get("curve") not in ("power", "power-toe"):
        return
    table_keys = {"cable.table_tension_lb"} | ({"cable.table_strain_pct"} if c["curve"] == "power-toe" else set())
    if table_keys & explicit and "cable.curve" not in explicit:
        c["curve"] = "table"      # a table given without naming the curve is the user's curve, as given
        return
    if c["curve"] == "power-toe":
        given = [k for k in ("cable.table_strain_pct", "cable.table_tension_lb") if k in explicit]
        if given:
            raise ConfigError(f"{source}: key '{given[0]}' is given beside cable.curve = 'power-toe', which derives "
                              f"the points from its parameters; set cable.curve = 'table' to give them yourself")
        # the power branch at the shipped strain grid (not the tree's, which holds the derived points)
        c["table_strain_pct"], c["table_tension_lb"] = power_toe_curve_points(
            _shared_presets()["cable"]["table_strain_pct"], c["curve_tension_at_ref_lb"],
            c["curve_reference_strain_pct"], c["curve_exponent"], c["curve_toe_tension_lb"], c["curve_toe_strain_pct"])
        return
    derived = power_curve_tension_lb(c["table_strain_pct"], c["curve_tension_at_ref_lb"],
                                     c["curve_reference_strain_pct"], c["curve_exponent"])
    given = c["table_tension_lb"]
    if "cable.table_tension_lb" in explicit and (len(given) != len(derived) or
                                                 not np.allclose(given, derived, rtol=1e-6, atol=1e-6)):
        raise ConfigError(f"{source}: key 'cable.table_tension_lb' = {c['table_tension_lb']!r} disagrees with "
                          f"cable.curve = 'power' (derived {[round(t, 3) for t in derived]}); set cable.curve = "
                          f"'table' to give the points yourself")
    c["table_tension_lb"] = derived


def _deep_merge(into: dict[str, Any], new: Mapping[str, Any]) -> None:
    for key, value in new.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _deep_merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def _field(dotted: str, default: Any) -> Field:
    """The schema of one key: the kind and shape of its default, the range of ``_BOUNDS``, the strictly positive
    keys or the unit suffix, the choices of ``CHOICES``."""
    if dotted in CHOICES:
        return Field("str", default, choices=CHOICES[dotted])
    if isinstance(default, bool):
        return Field("bool", default)
    if isinstance(default, str):
        return Field("str", default)
    if isinstance(default, list):
        proto = default[0] if default else 0.0
        table = dotted in TABLE_ORDER
        return Field("list", default, item=_field(dotted, proto), length=None if table else len(default),
                     min_length=2 if table else 0, order=TABLE_ORDER.get(dotted, ""))
    if dotted in _BOUNDS:
        rng = Range(*_BOUNDS[dotted])
    elif any(dotted.startswith(p) for p in _STRICTLY_POSITIVE):
        rng = POSITIVE
    elif dotted.endswith(_NONNEGATIVE_SUFFIXES):
        rng = NONNEGATIVE
    else:
        rng = schema.ANY
    return Field("number", default, range=rng)


def key_field(dotted: str, load: str = DEFAULT_LOAD) -> Field:
    """The schema of one configuration key of ``load`` (kind, range, choices): what a value may be, e.g. the
    support a distribution over the key must stay in. An unknown key is a ConfigError naming the nearest."""
    known = schema.flatten(_defaults_tree(load))
    if dotted not in known:
        raise schema.unknown(dotted, None, known)
    return _field(dotted, known[dotted])


def _check_value(dotted: str, value: Any, default: Any, source: str) -> Any:
    """Check ``value`` against the type/shape of ``default`` and the bounds of ``dotted``; return it normalised.
    A choice key of the cables (``cable.model``) takes one name or a list of 4 (cables 1..4)."""
    field = _field(dotted, default[0] if dotted in CHOICES and isinstance(default, list) else default)
    if dotted in CHOICES and isinstance(value, list):
        field = Field("list", value, item=field, length=4)
    checked = schema.check(dotted, value, field, source)
    if isinstance(value, int) and isinstance(default, int) and not isinstance(value, bool):
        return value              # an integer setting (an id, a count) stays an integer
    return checked


def _apply_overrides(tree: dict[str, Any], defaults: Mapping[str, Any], overrides: Mapping[str, Any],
                     source: str) -> None:
    known = schema.flatten(defaults)
    flat = schema.flatten(overrides)
    for dotted, value in flat.items():
        if dotted not in known:
            raise schema.unknown(dotted, value, known, source)
        node, key = _parent(tree, dotted)
        node[key] = _check_value(dotted, value, known[dotted], source)


def _validate_tree(tree: Mapping[str, Any], source: str) -> None:
    for dotted, value in schema.flatten(tree).items():
        _check_value(dotted, value, value, source)
    schema.check_rules(schema.flatten(tree), RULES, source)
    strain, tension = tree["cable"]["table_strain_pct"], tree["cable"]["table_tension_lb"]
    slopes = np.diff(tension) / np.diff(strain)
    for i in range(1, len(slopes)):
        if tree["cable"].get("curve") in ("power", "power-toe") and slopes[i] < slopes[i - 1] * (1.0 - 1e-9):
            raise ConfigError(f"{source}: the {tree['cable']['curve']} cable curve softens between {strain[i]} and {strain[i + 1]} % "
                              f"(slope {slopes[i]:.4g} < {slopes[i - 1]:.4g} lb/%); the model allows only stiffening curves (docs/model.md)")


def _view(cls, section: Mapping[str, Any], **given: Any):
    """A typed view of a tree section: its keys that are fields of ``cls``, lists as float arrays."""
    names = {f.name for f in dataclasses.fields(cls)} - set(given)
    return cls(**given, **{k: np.asarray(v, dtype=float) if isinstance(v, list) else v
                           for k, v in section.items() if k in names})


def _build(load_name: str, tree: dict[str, Any]) -> Config:
    _validate_tree(tree, source="configuration")
    c, a = tree["cable"], tree["aero"]
    model = c["model"] if isinstance(c["model"], list) else [c["model"]] * 4
    return Config(
        load_name=load_name, environment=_view(Environment, tree["environment"]), box=_view(Box, tree["box"]),
        load=_view(Load, tree["load"]), rig=_view(Rig, tree["rig"]), cable=_view(Cable, c, model=tuple(model)),
        aero=_view(Aero, a, unsteady_yaw=_view(UnsteadyYaw, a["unsteady_yaw"])),
        fwd_hook_actuator=_view(HookActuator, tree["actuator"]["fwd_hook"]), sim=_view(SimSettings, tree["sim"]),
        tree=tree)


def read_config_file(path: str | Path, text: str | None = None) -> dict[str, Any]:
    """Parse a partial configuration file (or its ``text``, named ``path``); a TOML syntax error names the file
    and line."""
    return schema.read_toml(path, "config file", text=text)


# the tables of a measured-run sidecar that are not configuration: the run's description, its instrument
# groups and the aircraft's hook stations (docs/model.md "Measured-run files")
SIDECAR_TABLES = ("run", "instruments", "aircraft")


def sidecar_config(sidecar: Mapping[str, Any], where: str | Path) -> "Config":
    """The configuration a run's ``sidecar`` (its TOML, read) declares: ``run.load`` selects the preset, every
    table but :data:`SIDECAR_TABLES` overrides it; an error names the sidecar ``where``."""
    load = sidecar.get("run", {}).get("load", DEFAULT_LOAD)
    if load not in LOAD_PRESETS:
        raise ConfigError(f"{where}: key 'run.load' = {load!r} is not a load preset; allowed: {', '.join(LOAD_PRESETS)}")
    try:
        return load_config(load, overrides=schema.flatten({k: v for k, v in sidecar.items()
                                                           if k not in SIDECAR_TABLES}))
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def load_config(load: str = DEFAULT_LOAD, config_file: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None, config_text: str | None = None) -> Config:
    """The effective configuration for a load preset, a partial TOML file and dotted-key overrides.

    A ``[load]`` table in ``config_file`` overrides the chosen preset's values. A ``[run]`` table (the
    measured-run sidecar's) is ignored here: it describes a run, not the model. ``config_text``: the partial
    configuration as TOML text instead of a file (``config_file``, if given, names it in errors).
    """
    defaults = _defaults_tree(load)
    tree = copy.deepcopy(defaults)
    explicit: set[str] = set()
    source = "configuration"
    if config_text is not None and config_file is None:
        config_file = "<text>"
    if config_file is not None:
        user = read_config_file(config_file, config_text)
        user.pop("run", None)
        source = f"config file '{config_file}'"
        _apply_overrides(tree, defaults, user, source=source)
        explicit |= set(schema.flatten(user))
    if overrides:
        nested = _nest(overrides)
        _apply_overrides(tree, defaults, nested, source="override")
        explicit |= set(schema.flatten(nested))
        source = "override" if config_file is None else source + " / override"
    _derive(tree, explicit, source)
    return _build(load, tree)


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys (``aero.cd_x``) as a nested tree; nested tables pass through."""
    nested: dict[str, Any] = {}
    for dotted, value in overrides.items():
        node, key = _parent(nested, dotted)
        if isinstance(value, Mapping) and isinstance(node.get(key), dict):
            _deep_merge(node[key], value)
        else:
            node[key] = value
    return nested


def _parent(tree: dict[str, Any], dotted: str) -> tuple[dict[str, Any], str]:
    """The table holding the dotted key (its tables created on the way) and the key's last part."""
    *path, key = dotted.split(".")
    for part in path:
        tree = tree.setdefault(part, {})
    return tree, key
