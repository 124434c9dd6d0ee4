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
* ``lco_<V>kt_psi_deg`` / ``lco_<V>kt_phi_deg``: the tunnel's limit-cycle amplitude (half peak-to-peak, deg) at
  V kt, a nonlinear target: a tunnel run from rest at the static equilibrium plus :data:`LCO_PERTURB_PSI_DEG`,
  :data:`LCO_DURATION_S` long, its last :data:`LCO_WINDOW_S` analysed (:func:`.lco.lco_analysis`); a run whose
  load tumbles or diverges has no amplitude (the residual is :data:`MISSING_PENALTY`).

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

from ..config import DEFAULT_LOAD, LOAD_PRESETS, Config
from ..load.linearize import linearize
from ..schema import INF, POSITIVE, Field, Range, check, check_table, error, read_toml
from ..sim.batch import BatchRun, run_batch
from ..units import deg_to_rad, kt_to_fps
from .lco import lco_analysis
from .modes import modes
from .trim import slack_airspeed_kt

_MODE_KEY = re.compile(r"^(?P<mode>[a-z0-9_]+?)_(?P<v>\d+(?:p\d+)?)kt_(?P<part>imag|real)_rad_s$")
_MARGIN_KEY = re.compile(r"^ach_(?P<part>gain_margin|phase_margin)_(?P<v>\d+(?:p\d+)?)kt_(?P<unit>db|deg)$")
_MARGIN_UNIT = {"gain_margin": "db", "phase_margin": "deg"}
_LCO_KEY = re.compile(r"^lco_(?P<v>\d+(?:p\d+)?)kt_(?P<part>psi|phi)_deg$")
SLACK_KEY = "rear_cable_slack_kt"
MISSING_PENALTY = 10.0      # residual (in tolerances) when a target's mode does not exist in the model
# The nonlinear target's measurement (the protocol of the paper's Fig. 2 comparison in docs/calibration.md: a small
# yaw disturbance, long enough for the cycle to settle): choices, not fitted.
LCO_PERTURB_PSI_DEG = 2.0   # choice: the initial yaw perturbation
LCO_DURATION_S = 150.0      # choice: the run's length
LCO_WINDOW_S = 30.0         # choice: the last part analysed
LCO_RECORD_EVERY = 5        # choice: steps per recorded sample (20 Hz at dt 0.01 s: the peaks of a 4 rad/s cycle
                            # within 0.3 %)
LCO_CHANNELS = ("psi_rad", "theta_rad", "phi_rad", "T1_lb", "T2_lb", "T3_lb", "T4_lb")   # what a run records


@dataclass(frozen=True)
class Target:
    """One reference number: ``value`` within ``tolerance`` (absolute, in the target's unit)."""
    name: str
    value: float
    tolerance: float
    mode: str | None = None          # mode-name prefix, ``_`` for spaces and dashes; "ach" for a margin; "lco"
                                     # for a limit-cycle amplitude; None for the slack speed
    airspeed_kt: float | None = None
    part: str | None = None          # "imag" | "real" | "gain_margin" | "phase_margin" | "psi" | "phi"


@dataclass
class TargetSet:
    targets: list[Target]
    skipped: dict[str, str] = field(default_factory=dict)   # name -> why it is not a calibration target


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower())


# One target table of a targets file (``tests/data/paper_targets.toml``); ``rel_tolerance`` wins over
# ``tolerance`` when both are given, and a tolerance is in the target's unit.
TARGET_FIELDS = {"paper": Field("number"), "tolerance": Field("number", range=POSITIVE),
                 "rel_tolerance": Field("number", range=POSITIVE), "held_out": Field("bool"), "why": Field("str")}
# One entry of a calibration split file's ``[targets]``: a mode (real, imag and their aims) or a value and its aim.
SPLIT_FIELDS = {"real": Field("number"), "imag": Field("number"), "aim_real": Field("number", range=POSITIVE),
                "aim_imag_fraction": Field("number", range=POSITIVE), "value": Field("number"),
                "aim": Field("number", range=POSITIVE), "aim_fraction": Field("number", range=POSITIVE),
                "psi": Field("number", range=POSITIVE), "phi": Field("number", range=POSITIVE)}
_MODE_SPLIT_KEYS = ("real", "imag", "aim_real", "aim_imag_fraction")


def parse_targets(tree: dict, source: str = "targets") -> TargetSet:
    """Targets from the parsed TOML ``tree``, each target table checked against :data:`TARGET_FIELDS`; a
    malformed entry is a one-line :class:`~conex_jsb.errors.ConfigError` naming the key, value and range."""
    out, skipped = [], {}
    for name, t in tree.items():
        if isinstance(t, dict) and t.get("held_out"):
            skipped[name] = "held out (never fitted): " + t.get("why", "")
            continue
        m = _MODE_KEY.match(name)
        mm = _MARGIN_KEY.match(name)
        ml = _LCO_KEY.match(name)
        is_target = bool(m or mm or ml or name == SLACK_KEY)
        if is_target and isinstance(t, dict):
            t = check_table(name, t, TARGET_FIELDS, source, defaults=False)
        if not isinstance(t, dict) or "paper" not in t:
            skipped[name] = "no 'paper' value"
            continue
        if mm and mm["unit"] != _MARGIN_UNIT[mm["part"]]:
            unit = _MARGIN_UNIT[mm["part"]]
            raise error(name, t, f"names a {mm['part'].replace('_', ' ')} in {mm['unit']}, which is in {unit} "
                        f"(did you mean 'ach_{mm['part']}_{mm['v']}kt_{unit}'?)", f"ach_{mm['part']}_<V>kt_{unit}",
                        source)
        if not is_target:
            skipped[name] = "not a mode frequency/damping, an ACH margin, an LCO amplitude or the slack speed"
            continue
        value = t["paper"]
        if "rel_tolerance" in t:
            tol = t["rel_tolerance"] * abs(value)
            if not tol > 0:
                raise error(f"{name}.rel_tolerance", t["rel_tolerance"], f"times |paper| = {abs(value)!r} is no "
                            "tolerance", "a 'tolerance' in (0, inf) when paper = 0", source)
        elif "tolerance" in t:
            tol = t["tolerance"]
        else:
            raise error(name, t, "has no 'tolerance' or 'rel_tolerance'",
                        f"tolerance {POSITIVE} or rel_tolerance {POSITIVE}", source)
        if m:
            out.append(Target(name, float(value), tol, m["mode"], float(m["v"].replace("p", ".")), m["part"]))
        elif mm:
            out.append(Target(name, float(value), tol, "ach", float(mm["v"].replace("p", ".")), mm["part"]))
        elif ml:
            out.append(Target(name, float(value), tol, "lco", float(ml["v"].replace("p", ".")), ml["part"]))
        else:
            out.append(Target(name, float(value), tol))
    return TargetSet(out, skipped)


_ORDINALS = {"second_": "2nd_", "third_": "3rd_"}


def split_targets_tree(tree: dict, source: str = "targets") -> dict:
    """The ``[targets]`` of a calibration split file (``tests/data/calibration_split.toml``) in the per-target
    format of :func:`parse_targets`, and its ``[held_out]`` entries as skipped ones (never fitted). Each entry
    is checked against :data:`SPLIT_FIELDS`.

    A mode entry ``<mode>_<V>kt = {real, imag, aim_real, aim_imag_fraction}`` becomes two targets,
    ``<mode>_<V>kt_real_rad_s`` (tolerance ``aim_real``) and ``..._imag_rad_s`` (tolerance ``aim_imag_fraction``
    times |imag|); ``{value, aim}`` and ``{value, aim_fraction}`` become one; an LCO amplitude
    ``lco_<V>kt_deg = {psi, phi, aim_fraction}`` becomes ``lco_<V>kt_psi_deg`` and ``lco_<V>kt_phi_deg``. Weights
    are residual / aim, as the split file says.
    """
    out: dict = {}
    for name, t in tree.get("targets", {}).items():
        t = check_table(f"targets.{name}", t, SPLIT_FIELDS, source, defaults=False)
        mode = name
        for word, short in _ORDINALS.items():
            if mode.startswith(word):
                mode = short + mode[len(word):]
        if "real" in t or "imag" in t:
            for key in _MODE_SPLIT_KEYS:
                if key not in t:
                    raise error(f"targets.{name}", t, f"has no '{key}'", "a mode target has " +
                                ", ".join(_MODE_SPLIT_KEYS), source)
            out[f"{mode}_real_rad_s"] = {"paper": t["real"], "tolerance": t["aim_real"]}
            out[f"{mode}_imag_rad_s"] = {"paper": t["imag"], "rel_tolerance": t["aim_imag_fraction"]}
        elif ("psi" in t or "phi" in t) and "aim_fraction" in t and mode.endswith("kt_deg"):
            for axis in ("psi", "phi"):             # an LCO amplitude: lco_<V>kt_deg = {psi, phi, aim_fraction}
                if axis in t:
                    out[f"{mode.removesuffix('_deg')}_{axis}_deg"] = {"paper": t[axis],
                                                                      "rel_tolerance": t["aim_fraction"]}
        elif "value" in t and ("aim" in t or "aim_fraction" in t):
            out[mode] = ({"paper": t["value"], "tolerance": t["aim"]} if "aim" in t
                         else {"paper": t["value"], "rel_tolerance": t["aim_fraction"]})
        else:
            raise error(f"targets.{name}", t, "is neither a mode nor a value target",
                        f"{', '.join(_MODE_SPLIT_KEYS)}; or value with aim or aim_fraction", source)
    for name, t in tree.get("held_out", {}).items():
        out[name] = {"held_out": True, "why": t.get("why", "") if isinstance(t, dict) else ""}
    return out


def load_targets(*paths: str | Path) -> TargetSet:
    """The targets of one or more files; a name in two files is an error naming both. A calibration split
    file (a ``[targets]`` table) contributes its targets; its ``[held_out]`` entries are listed as skipped."""
    out = TargetSet([])
    origin: dict[str, Path] = {}
    for path in map(Path, paths):
        tree = read_toml(path, "targets file")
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
    lco_speeds = sorted({t.airspeed_kt for t in targets if t.mode == "lco"})
    amplitudes = lco_amplitudes_deg(cfg, lco_speeds) if lco_speeds else {}
    for t in targets:
        if t.mode is None:
            v = slack_airspeed_kt(cfg)
            values[t.name] = math.inf if v is None else v
            continue
        if t.mode == "lco":
            values[t.name] = amplitudes[t.airspeed_kt][t.part]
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


def lco_amplitudes_deg(cfg: Config, speeds_kt: list[float]) -> dict[float, dict[str, float]]:
    """The tunnel's LCO amplitude (deg) of psi and phi at each of ``speeds_kt``: one batch of tunnel runs (the
    protocol of :data:`LCO_DURATION_S` and its neighbours, :func:`lco_rows`); NaN for a run that
    tumbled, diverged or found no equilibrium (a tumble is never an amplitude)."""
    return {v: ({q: r["amplitude_deg"][q] for q in ("psi", "phi")} if r["status"] == "ok"
                else {"psi": math.nan, "phi": math.nan})
            for v, r in zip(speeds_kt, lco_rows([cfg], list(speeds_kt))[0])}


def lco_rows(cfgs: list[Config], speeds_kt: list[float]) -> list[list[dict]]:
    """Per configuration, per speed: the LCO row of the calibration's protocol, one batch of tunnel runs.
    A row: ``airspeed_kt``, ``status`` ("ok", "tumbled" with ``t_tumble_s``, or "failed" with ``reason``),
    and for "ok" the psi, phi, theta amplitudes (deg, half peak-to-peak), the frequency (rad/s) and the
    fraction of the window a cable is slack."""
    dt = cfgs[0].sim.dt_s
    n = int(round(LCO_DURATION_S / dt))
    runs = [BatchRun(cfg, np.full(n + 1, kt_to_fps(v)), np.zeros(n + 1), {"psi_rad": deg_to_rad(LCO_PERTURB_PSI_DEG)})
            for cfg in cfgs for v in speeds_kt]
    res = run_batch(runs, dt, LCO_DURATION_S, LCO_RECORD_EVERY, LCO_CHANNELS)
    out: list[list[dict]] = []
    for j, v in enumerate(speeds_kt * len(cfgs)):
        if j % len(speeds_kt) == 0:
            out.append([])
        row: dict = {"airspeed_kt": float(v)}
        if res.status[j] != 0:
            row.update(status="failed", reason=res.errors[j])
        elif np.isfinite(res.t_tumble_s[j]):
            row.update(status="tumbled", t_tumble_s=float(res.t_tumble_s[j]))
        else:
            lco = lco_analysis(res.t_s, {q.rpartition("_")[0]: res.outputs[j][:, i] for i, q in enumerate(LCO_CHANNELS)},
                               LCO_WINDOW_S)
            row.update(status="ok", amplitude_deg={q: float(lco.amplitude_deg[q]) for q in ("psi", "phi", "theta")},
                       lco_frequency_rad_s=float(lco.lco_frequency_rad_s), slack_fraction=lco.slack_fraction)
        out[-1].append(row)
    return out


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
            raise error(m["key"], v, f"has no element {m['i']}")
        v = v[int(m["i"])]
    check(key, v, Field("number", note="only numbers can be calibrated"))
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
    bounds: list[tuple[float, float]] = field(default_factory=list)
    local_fits: list[dict] = field(default_factory=list)      # each local stage: its start, end and cost
    global_points: int = 0                                     # Latin hypercube points of the global stage
    identifiability: dict = field(default_factory=dict)
    seconds: float = 0.0
    front: list = field(default_factory=list)                 # :func:`front` rows, when the spec asks for them
    held_out: dict = field(default_factory=dict)              # the split files' [held_out] tables, as read
    start_config: str = ""                                    # the preset the fit started from

    def cost(self, values: dict[str, float]) -> float:
        return float(np.sum(residuals(values, self.targets) ** 2))

    def as_dict(self) -> dict:
        rows = []
        for t in self.targets:
            b, a = self.before[t.name], self.after[t.name]
            rows.append({"target": t.name, "paper": t.value, "tolerance": t.tolerance, "before": b, "after": a,
                         "within_before": bool(math.isfinite(b) and abs(b - t.value) <= t.tolerance),
                         "within_after": bool(math.isfinite(a) and abs(a - t.value) <= t.tolerance)})
        params = {}
        for i, (k, s, f) in enumerate(zip(self.keys, self.start, self.fitted)):
            params[k] = {"start": s, "fitted": f}
            if self.bounds:
                params[k]["bounds"] = list(self.bounds[i])
        return {"parameters": params, "cost_before": self.cost(self.before), "cost_after": self.cost(self.after),
                "targets": rows, "evaluations": self.evaluations, "skipped": self.skipped,
                "global_points": self.global_points, "local_fits": self.local_fits,
                "identifiability": self.identifiability, "seconds": self.seconds,
                **({"front": self.front} if self.front else {}),
                **({"held_out": self.held_out} if self.held_out else {}),
                **({"start_config": self.start_config} if self.start_config else {})}


def central_jacobian(fun: Callable[[np.ndarray], np.ndarray], u: np.ndarray, step: float = 0.01,
                     jump_ratio: float = 5.0, jump_aims: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """d residual / d u by central differences (``step`` of each parameter's range, one-sided at a bound), and a
    mask of the entries with a jump nearby: one side's change exceeds ``jump_aims`` aims over the step and
    ``jump_ratio`` times the other side's (python-control's margin pick changing crossover: no derivative)."""
    f0 = fun(u)
    jac = np.zeros((len(f0), len(u)))
    jumps = np.zeros_like(jac, dtype=bool)
    for i in range(len(u)):
        up, dn = u.copy(), u.copy()
        up[i] = min(1.0, u[i] + step)
        dn[i] = max(0.0, u[i] - step)
        fu, fd = fun(up), fun(dn)
        jac[:, i] = (fu - fd) / (up[i] - dn[i])
        if up[i] > u[i] and dn[i] < u[i]:
            a, b = np.abs(fu - f0), np.abs(f0 - fd)
            big = np.maximum(a, b)
            jumps[:, i] = (big > jump_aims) & (big > jump_ratio * np.minimum(a, b))
    return jac, jumps


def identifiability(jac: np.ndarray, keys: list[str], bounds: list[tuple[float, float]], x: np.ndarray,
                    pinned_below: float = 0.1, free_above: float = 0.5, target_names: list[str] | None = None,
                    jumps: np.ndarray | None = None) -> dict:
    """What the targets say about each parameter, from the Jacobian of the residuals (in aims) at the optimum.

    ``jac`` is d residual / d u with u each parameter's position across its bounds (0..1). The Gauss-Newton
    covariance ``(J^T J)^-1`` gives each parameter's spread in units of its bound range for one aim of misfit
    per target: below ``pinned_below`` the targets pin it, above ``free_above`` (or with no sensitivity) it is
    free; correlations above 0.9 in size name the pairs the targets cannot tell apart. A parameter at a bound
    whose gradient pushes it outward is marked ``at_bound`` (the bound, not the targets, holds it).
    """
    j = np.asarray(jac, dtype=float)
    excluded = []
    if jumps is not None and target_names is not None:
        bad = np.any(jumps, axis=1)
        excluded = [n for n, b in zip(target_names, bad) if b]
        j = j[~bad]
    # Gauss-Newton covariance with the singular values floored at 1e-3 aims per range: a direction the targets
    # cannot see gets a spread of ~1000 ranges (free), instead of being dropped by a pseudo-inverse
    _, s_all, vt_all = np.linalg.svd(j, full_matrices=True)
    s_full = np.zeros(len(keys))
    s_full[:len(s_all)] = s_all
    cov = vt_all.T @ np.diag(1.0 / np.maximum(s_full, 1e-3) ** 2) @ vt_all
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    sens = np.linalg.norm(j, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.nan_to_num(corr)
    u = np.array([(xi - lo) / (hi - lo) for xi, (lo, hi) in zip(x, bounds)])
    sv, vt = np.linalg.svd(j, full_matrices=False)[1:]
    out_params = {}
    for i, k in enumerate(keys):
        at = "low" if u[i] < 1e-3 else "high" if u[i] > 1 - 1e-3 else None
        if sens[i] < 0.05 or sd[i] > free_above:      # less than 1/20 of an aim over the whole range: free
            verdict = "free"
        elif sd[i] < pinned_below:
            verdict = "pinned"
        else:
            verdict = "weak"
        out_params[k] = {"sensitivity": float(sens[i]), "sd_of_range": float(sd[i]), "verdict": verdict,
                         "at_bound": at}
    pairs = [{"a": keys[a], "b": keys[b], "correlation": float(corr[a, b])}
             for a in range(len(keys)) for b in range(a + 1, len(keys)) if abs(corr[a, b]) > 0.9]
    weakest = vt[-1] if len(sv) == len(keys) else np.zeros(len(keys))
    return {"parameters": out_params, "correlated_pairs": pairs, "singular_values": [float(v) for v in sv],
            "weakest_direction": {k: float(w) for k, w in zip(keys, weakest) if abs(w) > 0.2},
            "targets_without_derivative": excluded,
            "sensitivity_by_target": None if target_names is None else {
                n: {k: float(v) for k, v in zip(keys, row)} for n, row in zip(target_names, np.asarray(jac))},
            "correlation": [[float(c) for c in row] for row in corr]}


def identify_at(cfg: Config, keys: list[str], bounds: list[tuple[float, float]], targets: list[Target],
                x: list[float], rel_step: float = 0.01, fun_x: Callable | None = None) -> dict:
    """:func:`identifiability` at the values ``x`` of ``keys`` (Jacobian by :func:`central_jacobian`)."""
    lo = np.array([b[0] for b in bounds], dtype=float)
    span = np.array([b[1] - b[0] for b in bounds], dtype=float)
    if fun_x is None:
        def fun_x(xx):
            return residuals(measure(cfg.replace(_overrides(cfg, keys, xx)), targets), targets)
    u = (np.asarray(x, dtype=float) - lo) / span
    jac, jumps = central_jacobian(lambda uu: fun_x(np.clip(lo + uu * span, lo, lo + span)), u, step=rel_step)
    return identifiability(jac, keys, bounds, np.asarray(x, dtype=float), target_names=[t.name for t in targets],
                           jumps=jumps)


# The calibration spec's schema (conex_jsb.schema): kind, default, range or choices of every key. The
# defaults here are also :func:`calibrate`'s.
CALIBRATION_FIELDS = {
    "load": Field("str", DEFAULT_LOAD, choices=LOAD_PRESETS),
    "targets": Field("names", required=True),
    "method": Field("str", "lhs", choices=("lhs", "de")),
    "starts": Field("int", 0, range=Range(0, INF)),
    "local_starts": Field("int", 1, range=Range(1, INF)),
    "seed": Field("int", 0, range=Range(0, 2 ** 32 - 1)),
    "max_nfev": Field("int", None, range=Range(1, INF)),
    "de_maxiter": Field("int", 20, range=Range(1, INF)),
    "de_popsize": Field("int", 8, range=Range(1, INF)),
}
FRONT_FIELDS = {"target": Field("str", None), "factors": Field("list", [], item=Field("number", range=POSITIVE))}
SPEC_FIELDS = {"calibration": Field("table", {}), "fixed": Field("table", {}), "parameters": Field("table", {}),
               "front": Field("table", {})}
BOUNDS = Field("list", length=2, item=Field("number"))
_D = {k: f.default for k, f in CALIBRATION_FIELDS.items()}


def calibrate(cfg: Config, keys: list[str], bounds: list[tuple[float, float]], targets: list[Target],
              skipped: dict[str, str] | None = None, on_eval: Callable[[list[float], float], None] | None = None,
              rel_step: float = 0.01, grid_points: int = 5, starts: int = _D["starts"],
              local_starts: int = _D["local_starts"], seed: int = _D["seed"], max_nfev: int | None = _D["max_nfev"],
              local_only: bool = False, method: str = _D["method"], de_maxiter: int = _D["de_maxiter"],
              de_popsize: int = _D["de_popsize"]) -> Calibration:
    """Fit the scalar config values ``keys`` (dotted, or ``key[i]`` for a list element) within ``bounds`` so the
    model meets ``targets`` in least squares (residuals in tolerances).

    Stages: a global stage, then local bounded least squares (scipy's trust-region reflective) in each
    parameter's position across its bounds (steps of ``rel_step`` of the range). The global stage is ``starts``
    points of a Latin hypercube over the bounds (seeded by ``seed``, so a rerun is identical) or, when
    ``starts`` is 0 and there are one or two keys, a grid of ``grid_points`` per key (a margin is
    python-control's pick among several crossovers, so it jumps where the pick changes; a local fit from a flat
    side would not move). The local stage runs from the best ``local_starts`` of the global points and the
    values in ``cfg``; the best end wins. ``method = "de"`` makes the global stage scipy's differential evolution
    (seeded, ``de_maxiter`` generations of ``de_popsize`` x parameters members, one worker): it needs no
    derivative, so it crosses the margins' jumps where a local fit stops; its best member then starts the local
    stage. ``local_only`` skips the global stage (the final stage alone, from the
    values in ``cfg``). ``start`` in the result is the values in ``cfg``; ``identifiability`` is
    :func:`identifiability` at the optimum."""
    import time
    t0 = time.perf_counter()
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
    lo_b = np.array([b[0] for b in bounds], dtype=float)
    span = np.array([b[1] - b[0] for b in bounds], dtype=float)
    count = [0]

    def to_x(u) -> np.ndarray:
        return np.clip(lo_b + np.asarray(u, dtype=float) * span, lo_b, lo_b + span)

    def values_at(x) -> dict[str, float]:
        return measure(cfg.replace(_overrides(cfg, keys, x)), targets)

    def fun_x(x):
        count[0] += 1
        try:
            r = residuals(values_at(x), targets)
        except (ValueError, RuntimeError, np.linalg.LinAlgError):   # no equilibrium / no linear model there
            r = np.full(len(targets), MISSING_PENALTY)
        if on_eval:
            on_eval(list(map(float, x)), float(np.sum(r ** 2)))
        return r

    before = values_at(start)
    u_start = (np.array(start) - lo_b) / span
    candidates = [(float(np.sum(residuals(before, targets) ** 2)), u_start)]
    n_global = 0
    if not local_only and method == "de":
        from scipy.optimize import differential_evolution
        de = differential_evolution(lambda u: float(np.sum(fun_x(to_x(u)) ** 2)), [(0.0, 1.0)] * len(keys),
                                    maxiter=de_maxiter, popsize=de_popsize, seed=seed, polish=False, tol=1e-6,
                                    init="latinhypercube", x0=u_start, workers=1, updating="immediate")
        candidates.append((float(de.fun), np.asarray(de.x)))
        n_global = int(de.nfev)
    elif not local_only:
        if method != "lhs":
            raise ValueError(f"calibration method {method!r} is unknown; allowed: lhs, de")
        if starts > 0:
            from scipy.stats import qmc
            pts = qmc.LatinHypercube(d=len(keys), seed=seed).random(starts)
        elif grid_points > 1 and len(keys) <= 2:
            axes = [np.linspace(0.0, 1.0, grid_points) for _ in keys]
            pts = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(keys), -1).T
        else:
            pts = np.zeros((0, len(keys)))
        for u in pts:
            candidates.append((float(np.sum(fun_x(to_x(u)) ** 2)), u))
        n_global = len(pts)
    # the start in cfg is always one local start; the best global points are the others
    chosen = [candidates[0]] + sorted(candidates[1:], key=lambda c: c[0])[:max(0, local_starts - 1)]
    if local_starts <= 1 and len(candidates) > 1:
        chosen = [min(candidates, key=lambda c: c[0])]
    fits, best = [], None
    for c0, u0 in chosen:
        sol = least_squares(lambda u: fun_x(to_x(u)), u0, bounds=(0.0, 1.0), diff_step=rel_step,
                            xtol=1e-4, ftol=1e-6, max_nfev=max_nfev)
        cost = float(np.sum(sol.fun ** 2))
        fits.append({"start": list(map(float, to_x(u0))), "start_cost": c0, "fitted": list(map(float, to_x(sol.x))),
                     "cost": cost, "evaluations": int(sol.nfev)})
        if best is None or cost < best[0]:
            best = (cost, sol)
    sol = best[1]
    u_best = np.asarray(sol.x, dtype=float)
    ident = identify_at(cfg, list(keys), list(bounds), targets, list(to_x(u_best)), rel_step, fun_x)
    fitted = list(map(float, to_x(u_best)))
    cal = Calibration(list(keys), start, fitted, targets, before, values_at(fitted), count[0], dict(skipped or {}),
                      list(bounds), fits, n_global, ident)
    cal.seconds = time.perf_counter() - t0
    return cal


@dataclass(frozen=True)
class CalibrationSpec:
    """A calibration declared in a TOML file (``configs/calibration.toml``): what to fit, in which bounds,
    against which targets, with which fixed choices and which global stage."""
    load: str
    targets: list[Path]
    keys: list[str]
    bounds: list[tuple[float, float]]
    fixed: dict
    path: Path
    stages: dict                             # calibrate()'s keywords of CALIBRATION_FIELDS: starts, method, seed, ...
    front_target: str | None                 # a target whose weight the front scales up
    front_factors: tuple


def read_spec(path: str | Path) -> CalibrationSpec:
    """The spec file, checked against :data:`CALIBRATION_FIELDS` (one-line :class:`~conex_jsb.errors.ConfigError`
    naming the key, the value and what is allowed); target paths are relative to it."""
    path = Path(path)
    src = str(path)
    tree = check_table("", read_toml(path, "calibration spec"), SPEC_FIELDS, src)
    c = check_table("calibration", tree["calibration"], CALIBRATION_FIELDS, src)
    fr = check_table("front", tree["front"], FRONT_FIELDS, src)
    keys, bounds = [], []
    for k, b in tree["parameters"].items():
        lo, hi = check(f"parameters.{k}", b, BOUNDS, src)
        if not lo < hi:
            raise error(f"parameters.{k}", b, "must have low < high", "[low, high] with low < high", src)
        keys.append(k)
        bounds.append((lo, hi))
    if not keys:
        raise error("parameters", tree["parameters"], "names no parameter to fit",
                    'a table of key = [low, high], e.g. "aero.cd_x" = [0.8, 2.5]', src)
    if not c["targets"]:
        raise error("calibration.targets", c["targets"], "names no target file",
                    "a list of target files, relative to the spec", src)
    stages = {k: v for k, v in c.items() if k not in ("load", "targets")}
    return CalibrationSpec(c["load"], [path.parent / t for t in c["targets"]], keys, bounds, tree["fixed"], path,
                           stages, fr["target"], tuple(fr["factors"]))


def run_spec(spec: CalibrationSpec, cfg: Config | None = None, on_eval=None, local_only: bool = False,
             starts: int | None = None) -> Calibration:
    """Run a spec from ``cfg`` (default: its ``load`` preset with its ``fixed`` values applied)."""
    from ..config import load_config
    if cfg is None:
        cfg = load_config(spec.load, overrides=spec.fixed)
    tset = load_targets(*spec.targets)
    stages = {**spec.stages, **({} if starts is None else {"starts": starts})}
    cal = calibrate(cfg, spec.keys, spec.bounds, tset.targets, tset.skipped, on_eval=on_eval, local_only=local_only,
                    **stages)
    for path in spec.targets:
        cal.held_out.update(tomllib.loads(Path(path).read_text()).get("held_out", {}))
    cal.start_config = cfg.load_name
    if spec.front_target and not local_only:
        import time
        t0 = time.perf_counter()
        cal.front = front(cfg, cal, spec.front_target, spec.front_factors)
        cal.seconds += time.perf_counter() - t0
    return cal


def front(cfg: Config, cal: Calibration, target: str, factors) -> list[dict]:
    """Which targets pull against ``target``: from the optimum of ``cal``, local fits with that target's aim
    divided by each factor (its weight multiplied). Each row: the factor, the fitted values, every target's
    value, the target's own residual and the cost of the others (in the original aims)."""
    if target not in {t.name for t in cal.targets}:
        raise ValueError(f"front: target {target!r} is not one of the calibration's targets")
    rows = []
    start = cfg.replace(_overrides(cfg, cal.keys, cal.fitted))
    for f in factors:
        weighted = [Target(t.name, t.value, t.tolerance / f if t.name == target else t.tolerance, t.mode,
                           t.airspeed_kt, t.part) for t in cal.targets]
        c = calibrate(start, cal.keys, cal.bounds, weighted, local_only=True)
        r = residuals(c.after, cal.targets)
        own = [i for i, t in enumerate(cal.targets) if t.name == target][0]
        rows.append({"factor": float(f), "fitted": dict(zip(cal.keys, c.fitted)), "values": c.after,
                     "residual": float(r[own]), "cost_of_others": float(np.sum(np.delete(r, own) ** 2)),
                     "residuals": {t.name: float(x) for t, x in zip(cal.targets, r)}})
    return rows
