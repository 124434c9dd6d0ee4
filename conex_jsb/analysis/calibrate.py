"""Calibrate estimated model values against reference results (the paper's, or a user's measured ones).

Targets come from a TOML file in the format of ``tests/data/paper_targets.toml``: one table per target,
``paper = value`` and ``tolerance = abs`` or ``rel_tolerance = fraction``. The table's name says what is
measured:

* ``<mode>_<V>kt_imag_rad_s`` / ``<mode>_<V>kt_real_rad_s``: a mode's imaginary / real part (rad/s) at V kt
  (``<mode>`` is a mode name of :mod:`.modes` with ``_`` for spaces and ``-``, e.g. ``roll_yaw``,
  ``lateral_pendulum``; the first mode whose name starts with it);
* ``rear_cable_slack_kt``: the airspeed where the first rear cable goes slack (kt);
* ``ach_gain_margin_<V>kt_db`` / ``ach_phase_margin_<V>kt_deg``: the lagged-roll ACH's gain margin (dB) /
  phase margin (deg) at V kt with the configuration's gains, python-control's pick (the smallest margins,
  as MATLAB's ``margin`` reports them; :func:`conex_jsb.control.design.analyse_ach`).

Other tables (onset speeds, bands) are not calibration targets and are listed as skipped. The fit is a
bounded least squares over the chosen config keys; each residual is ``(model - target) / tolerance``, so the
weights are the tolerances the file declares, never chosen after the fact.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.optimize import least_squares

from ..config import Config
from .linearize import linearize
from .modes import modes
from .trim import slack_airspeed_kt

_MODE_KEY = re.compile(r"^(?P<mode>[a-z0-9_]+?)_(?P<v>\d+(?:p\d+)?)kt_(?P<part>imag|real)_rad_s$")
_MARGIN_KEY = re.compile(r"^ach_(?P<part>gain_margin|phase_margin)_(?P<v>\d+(?:p\d+)?)kt_(?P<unit>db|deg)$")
_MARGIN_UNIT = {"gain_margin": "db", "phase_margin": "deg"}
SLACK_KEY = "rear_cable_slack_kt"
MISSING_PENALTY = 10.0      # residual (in tolerances) when a target's mode does not exist in the model


@dataclass(frozen=True)
class Target:
    """One reference number: ``value`` within ``tolerance`` (absolute, in the target's unit)."""
    name: str
    value: float
    tolerance: float
    mode: str | None = None          # mode-name prefix, ``_`` for spaces and dashes; "ach" for a margin;
                                     # None for the slack speed
    airspeed_kt: float | None = None
    part: str | None = None          # "imag" | "real" | "gain_margin" | "phase_margin"


@dataclass
class TargetSet:
    targets: list[Target]
    skipped: dict[str, str] = field(default_factory=dict)   # name -> why it is not a calibration target


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower())


def parse_targets(tree: dict, source: str = "targets") -> TargetSet:
    """Targets from the parsed TOML ``tree``; a malformed entry is an error naming it."""
    out, skipped = [], {}
    for name, t in tree.items():
        if isinstance(t, dict) and t.get("held_out"):
            skipped[name] = "held out (never fitted): " + t.get("why", "")
            continue
        if not isinstance(t, dict) or "paper" not in t:
            skipped[name] = "no 'paper' value"
            continue
        m = _MODE_KEY.match(name)
        mm = _MARGIN_KEY.match(name)
        if mm and mm["unit"] != _MARGIN_UNIT[mm["part"]]:
            raise ValueError(f"{source}: [{name}]: a {mm['part'].replace('_', ' ')} is in "
                             f"{_MARGIN_UNIT[mm['part']]} (name it ach_{mm['part']}_<V>kt_{_MARGIN_UNIT[mm['part']]})")
        if not (m or mm or name == SLACK_KEY):
            skipped[name] = "not a mode frequency/damping, an ACH margin or the slack speed"
            continue
        value = t["paper"]
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{source}: [{name}] paper = {value!r}: must be a finite number")
        if "rel_tolerance" in t:
            tol = float(t["rel_tolerance"]) * abs(value)
        elif "tolerance" in t:
            tol = float(t["tolerance"])
        else:
            raise ValueError(f"{source}: [{name}] has no 'tolerance' or 'rel_tolerance' (allowed: a number > 0)")
        if not (tol > 0 and math.isfinite(tol)):
            raise ValueError(f"{source}: [{name}] tolerance = {tol!r}: must be a finite number > 0")
        if m:
            out.append(Target(name, float(value), tol, m["mode"], float(m["v"].replace("p", ".")), m["part"]))
        elif mm:
            out.append(Target(name, float(value), tol, "ach", float(mm["v"].replace("p", ".")), mm["part"]))
        else:
            out.append(Target(name, float(value), tol))
    return TargetSet(out, skipped)


_ORDINALS = {"second_": "2nd_", "third_": "3rd_"}


def split_targets_tree(tree: dict, source: str = "targets") -> dict:
    """The ``[targets]`` of a calibration split file (``tests/data/calibration_split.toml``) in the per-target
    format of :func:`parse_targets`, and its ``[held_out]`` entries as skipped ones (never fitted).

    A mode entry ``<mode>_<V>kt = {real, imag, aim_real, aim_imag_fraction}`` becomes two targets,
    ``<mode>_<V>kt_real_rad_s`` (tolerance ``aim_real``) and ``..._imag_rad_s`` (tolerance ``aim_imag_fraction``
    times |imag|); ``{value, aim}`` and ``{value, aim_fraction}`` become one. Weights are residual / aim, as
    the split file says.
    """
    out: dict = {}
    for name, t in tree.get("targets", {}).items():
        if not isinstance(t, dict):
            raise ValueError(f"{source}: [targets] {name} = {t!r}: must be a table")
        mode = name
        for word, short in _ORDINALS.items():
            if mode.startswith(word):
                mode = short + mode[len(word):]
        if "real" in t or "imag" in t:
            try:
                out[f"{mode}_real_rad_s"] = {"paper": t["real"], "tolerance": t["aim_real"]}
                out[f"{mode}_imag_rad_s"] = {"paper": t["imag"], "rel_tolerance": t["aim_imag_fraction"]}
            except KeyError as e:
                raise ValueError(f"{source}: [targets] {name} has no {e.args[0]!r} (a mode target has real, imag, "
                                 f"aim_real, aim_imag_fraction)") from None
        elif "value" in t and ("aim" in t or "aim_fraction" in t):
            out[mode] = ({"paper": t["value"], "tolerance": t["aim"]} if "aim" in t
                         else {"paper": t["value"], "rel_tolerance": t["aim_fraction"]})
        else:
            raise ValueError(f"{source}: [targets] {name} = {t!r}: expected real/imag/aim_real/aim_imag_fraction "
                             f"or value with aim or aim_fraction")
    for name, t in tree.get("held_out", {}).items():
        out[name] = {"held_out": True, "why": t.get("why", "") if isinstance(t, dict) else ""}
    return out


def load_targets(*paths: str | Path) -> TargetSet:
    """The targets of one or more files; a name in two files is an error naming both. A calibration split
    file (a ``[targets]`` table) contributes its targets; its ``[held_out]`` entries are listed as skipped."""
    out = TargetSet([])
    origin: dict[str, Path] = {}
    for path in map(Path, paths):
        try:
            tree = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise ValueError(f"{path}: cannot read the targets: {e}") from e
        if isinstance(tree.get("targets"), dict):
            tree = split_targets_tree(tree, str(path))
        for name in tree:
            if name in origin:
                raise ValueError(f"{path}: [{name}] is already a target in {origin[name]}")
            origin[name] = path
        t = parse_targets(tree, str(path))
        out.targets += t.targets
        out.skipped.update(t.skipped)
    return out


def measure(cfg: Config, targets: list[Target]) -> dict[str, float]:
    """The model's value of each target (NaN for a mode the model does not have at that airspeed; an
    infinite margin for a loop that never crosses)."""
    from ..control.design import design_ach
    values: dict[str, float] = {}
    linear: dict[float, object] = {}
    by_speed: dict[float, list] = {}
    for t in targets:
        if t.mode is None:
            v = slack_airspeed_kt(cfg)
            values[t.name] = math.inf if v is None else v
            continue
        if t.airspeed_kt not in linear:
            linear[t.airspeed_kt] = linearize(cfg, t.airspeed_kt)
        if t.mode == "ach":
            a = design_ach(cfg, t.airspeed_kt, linear=linear[t.airspeed_kt])
            values[t.name] = a.gain_margin_db if t.part == "gain_margin" else a.phase_margin_deg
            continue
        if t.airspeed_kt not in by_speed:
            by_speed[t.airspeed_kt] = modes(linear[t.airspeed_kt])
        found = [m for m in by_speed[t.airspeed_kt] if _norm(m.name).startswith(t.mode)]
        if not found:
            values[t.name] = math.nan
        else:
            values[t.name] = found[0].imag_rad_s if t.part == "imag" else found[0].real_rad_s
    return values


def residuals(values: dict[str, float], targets: list[Target]) -> np.ndarray:
    r = []
    for t in targets:
        v = values[t.name]
        r.append((v - t.value) / t.tolerance if math.isfinite(v) else MISSING_PENALTY)
    return np.array(r)


_INDEXED = re.compile(r"^(?P<key>[A-Za-z0-9_.\-]+)\[(?P<i>\d+)\]$")


def _get(cfg: Config, key: str) -> float:
    """A scalar config value: ``aero.cd_x``, or one element of a list, ``load.inertia_slug_ft2[2]``."""
    m = _INDEXED.match(key)
    v = cfg.value(m["key"]) if m else cfg.value(key)
    if m:
        if not isinstance(v, list) or int(m["i"]) >= len(v):
            raise ValueError(f"{key}: {m['key']} = {v!r} has no element {m['i']}")
        v = v[int(m["i"])]
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ValueError(f"{key} = {v!r}: only scalar numeric values can be calibrated")
    return float(v)


def _overrides(cfg: Config, keys: list[str], x) -> dict:
    out: dict = {}
    for k, v in zip(keys, x):
        m = _INDEXED.match(k)
        if m:
            lst = list(out.get(m["key"], cfg.value(m["key"])))
            lst[int(m["i"])] = float(v)
            out[m["key"]] = lst
        else:
            out[k] = float(v)
    return out


@dataclass
class Calibration:
    keys: list[str]
    start: list[float]
    fitted: list[float]
    targets: list[Target]
    before: dict[str, float]
    after: dict[str, float]
    evaluations: int
    skipped: dict[str, str]

    def cost(self, values: dict[str, float]) -> float:
        return float(np.sum(residuals(values, self.targets) ** 2))

    def as_dict(self) -> dict:
        rows = []
        for t in self.targets:
            b, a = self.before[t.name], self.after[t.name]
            rows.append({"target": t.name, "paper": t.value, "tolerance": t.tolerance, "before": b, "after": a,
                         "within_after": bool(math.isfinite(a) and abs(a - t.value) <= t.tolerance)})
        return {"parameters": {k: {"start": s, "fitted": f} for k, s, f in zip(self.keys, self.start, self.fitted)},
                "cost_before": self.cost(self.before), "cost_after": self.cost(self.after), "targets": rows,
                "evaluations": self.evaluations, "skipped": self.skipped}


def calibrate(cfg: Config, keys: list[str], bounds: list[tuple[float, float]], targets: list[Target],
              skipped: dict[str, str] | None = None, on_eval: Callable[[list[float], float], None] | None = None,
              rel_step: float = 0.01, grid_points: int = 5) -> Calibration:
    """Fit the scalar config values ``keys`` (dotted, or ``key[i]`` for a list element) within ``bounds`` so the model meets ``targets`` in least squares
    (residuals in tolerances).

    The local fit starts from the best of the values in ``cfg`` and, for one or two keys, a grid of
    ``grid_points`` per key across the bounds (a margin is python-control's pick among several crossovers, so
    it jumps where the pick changes; a local fit from a flat side would not move). ``start`` in the result is
    the values in ``cfg``."""
    if not targets:
        raise ValueError("no calibration targets (see conex_jsb.analysis.calibrate for the accepted names)")
    if len(bounds) != len(keys):
        raise ValueError(f"{len(keys)} parameters but {len(bounds)} bounds")
    start = []
    for k, (lo, hi) in zip(keys, bounds):
        v = _get(cfg, k)
        if not lo < hi:
            raise ValueError(f"{k}: bounds [{lo}, {hi}] must satisfy lower < upper")
        start.append(float(min(max(v, lo), hi)))
    count = [0]

    def values_at(x) -> dict[str, float]:
        return measure(cfg.replace(_overrides(cfg, keys, x)), targets)

    def fun(x):
        count[0] += 1
        r = residuals(values_at(x), targets)
        if on_eval:
            on_eval(list(map(float, x)), float(np.sum(r ** 2)))
        return r

    before = values_at(start)
    x0, best = start, float(np.sum(residuals(before, targets) ** 2))
    if grid_points > 1 and len(keys) <= 2:
        axes = [np.linspace(lo, hi, grid_points) for lo, hi in bounds]
        for x in np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(keys), -1).T:
            c = float(np.sum(fun(x) ** 2))
            if c < best:
                x0, best = list(map(float, x)), c
    sol = least_squares(fun, x0, bounds=([b[0] for b in bounds], [b[1] for b in bounds]), diff_step=rel_step,
                        xtol=1e-4, ftol=1e-6)
    fitted = list(map(float, sol.x))
    return Calibration(list(keys), start, fitted, targets, before, values_at(fitted), count[0], dict(skipped or {}))
