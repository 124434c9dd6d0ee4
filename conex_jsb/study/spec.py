"""Study files: schema, validation and expansion into cases.

A study is a TOML file with the sections ``[study]`` (name, kind ``tunnel | modal | flight``, load preset,
optional partial configuration, seed, samples, batch size), ``[base]`` (configuration overrides), ``[run]``
(what one run does: the keys of :data:`RUN_FIELDS` for its kind), ``[grid]`` (every combination of these
values), ``[random]`` (Monte Carlo distributions, :data:`DISTRIBUTIONS`) and ``[metrics]``; docs/studies.md
shows an annotated example. The schema below (conex_jsb.schema fields) is the reference for keys and defaults.

A swept key is a configuration key (``section.key``, validated against the configuration schema), ``load``
(the preset), ``run.KEY`` (a run setting) or ``run.perturb.NAME_UNIT`` (an initial perturbation). Every
error names the key, the value and what is allowed.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import DEFAULT_LOAD, LOAD_PRESETS, ConfigError, Config, load_config
from ..schema import (FLIGHT_AIRSPEED_KT, FLIGHT_DURATION, INF, LOAD_AIRSPEED_KT, POSITIVE, Field, Range, check, check_table, error,
                      flatten, read_toml, unknown)
from ..sim.inputs import INPUT_KINDS

KINDS = ("tunnel", "modal", "flight")
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std"),
                 "choice": ("values",)}
MAX_CASES = 1_000_000
# Who flies the load (``run.control``): nobody, the active cargo hook (the tunnel's lagged-roll ACH of paper
# eq. 6; in flight the gain schedule designed on the coupled aircraft), or the ACH and the rear cable-length
# controller (paper Fig. 22). Gains and on-times: the configuration's [controllers.*].
CONTROL_MODES = ("open-loop", "ach", "ach+cable-length")


class StudyError(ConfigError):
    """A study file is malformed: the message names the key, the value and what is allowed."""


# ----------------------------------------------------------------------------------------------------------
# The schema (conex_jsb.schema): kind, default, range or choices of every key.
# ----------------------------------------------------------------------------------------------------------
def _num(default, low=-INF, high=INF, low_inc=True, high_inc=True, kind="number") -> Field:
    return Field(kind, default, range=Range(low, high, low_inc, high_inc))


def _int(default, low, high) -> Field:
    return _num(default, low, high, kind="int")


STUDY_FIELDS = {
    "name": Field("str", "study"),
    "description": Field("str", ""),
    "kind": Field("str", "tunnel", choices=KINDS),
    "load": Field("str", DEFAULT_LOAD, choices=LOAD_PRESETS),
    "config": Field("str", ""),
    "seed": _int(0, 0, 2 ** 63 - 1),
    "samples": _int(1, 1, MAX_CASES),
    "batch_size": _int(16, 1, 4096),
}
RUN_FIELDS = {
    "tunnel": {
        "duration_s": _num(60.0, 0.0, 3600.0, low_inc=False),
        "airspeed_kt": Field("number", 78.0, range=LOAD_AIRSPEED_KT),
        "airspeed_end_kt": Field("number", None, range=LOAD_AIRSPEED_KT),
        "ramp_start_s": _num(0.0, 0.0, 3600.0),
        "ramp_end_s": _num(None, 0.0, 3600.0),
        "input": Field("str", "none", choices=tuple(k for k in INPUT_KINDS if k != "csv")),
        "perturb": Field("table", {}),
        "sample_rate_hz": _num(20.0, 0.0, 1000.0, low_inc=False),
        "control": Field("str", "open-loop", choices=CONTROL_MODES),
        "airspeed_error_kt": _num(0.0, -LOAD_AIRSPEED_KT.hi, LOAD_AIRSPEED_KT.hi),
    },
    "modal": {
        "airspeed_kt": Field("number", 78.0, range=LOAD_AIRSPEED_KT),
    },
    "flight": {
        "duration_s": Field("number", 10.0, range=FLIGHT_DURATION.range),
        "airspeed_kt": Field("number", 60.0, range=FLIGHT_AIRSPEED_KT),
        "altitude_ft": _num(1000.0, 0.0, 20000.0),
        "n_sub": _int(4, 1, 1000),
        "perturb": Field("table", {}),
        "sample_rate_hz": _num(20.0, 0.0, 120.0, low_inc=False),
        "control": Field("str", "open-loop", choices=CONTROL_MODES),
        "airspeed_error_kt": _num(0.0, -FLIGHT_AIRSPEED_KT.hi, FLIGHT_AIRSPEED_KT.hi),
    },
}
METRICS = {
    # name: (kinds that compute it, description)
    "lco_psi_deg": (("tunnel", "flight"), "half peak-to-peak of psi over the last window_s"),
    "lco_phi_deg": (("tunnel", "flight"), "half peak-to-peak of phi over the last window_s"),
    "lco_amplitude_deg": (("tunnel", "flight"), "the larger of lco_psi_deg and lco_phi_deg"),
    "min_rear_tension_lb": (("tunnel", "flight"), "minimum tension of cables 1, 2 (rear hook) after settle_s"),
    "min_tension_lb": (("tunnel", "flight"), "minimum tension of any cable after settle_s"),
    "peak_hook_force_g": (("tunnel", "flight"), "largest hook force magnitude (either hook) after settle_s"),
    "peak_tension_lb": (("tunnel", "flight"), "largest tension of any cable after settle_s"),
    "rear_slack_fraction": (("tunnel", "flight"), "fraction of the samples after settle_s with a rear cable at or "
                            "below slack_threshold_lb"),
    "peak_hook_travel_ft": (("tunnel", "flight"), "largest forward hook command |y_cmd| after settle_s"),
    "peak_hook_rate_fps": (("tunnel", "flight"), "largest rate of the forward hook command after settle_s"),
    "slack_onset_kt": (("tunnel",), "airspeed when a cable first goes slack in the run (a ramp run); NaN if never"),
    "static_slack_onset_kt": (("tunnel", "modal"), "airspeed where a rear cable goes slack in static equilibrium "
                              "(analysis.trim.slack_airspeed_kt); NaN if taut up to slack_scan_max_kt"),
    "min_damping": (("modal",), "smallest damping ratio of the oscillatory modes of the linear model (open loop)"),
    "min_damping_mode": (("modal",), "the name of that mode"),
    "max_real_rad_s": (("modal",), "largest real part of any eigenvalue (> 0: unstable)"),
}
METRIC_FIELDS = {
    "keep": Field("names", None),
    "window_s": _num(20.0, 0.0, 3600.0, low_inc=False),
    "settle_s": _num(0.0, 0.0, 3600.0),
    "slack_threshold_lb": _num(0.0, 0.0),
    "slack_scan_max_kt": _num(200.0, 0.0, LOAD_AIRSPEED_KT.hi, low_inc=False),
    "stable_amplitude_deg": _num(1.0, 0.0, 90.0, low_inc=False),
}
DEFAULT_METRICS = {
    "tunnel": ("lco_psi_deg", "lco_phi_deg", "lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"),
    "modal": ("min_damping", "min_damping_mode", "max_real_rad_s"),
    "flight": ("lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"),
}
# Columns every result row carries (effective values, whether swept or not), for the envelope plots.
EFFECTIVE = ("weight_lb", "cable_length_ft", "airspeed_kt")


def _check_table(where: str, table: Any, fields: Mapping[str, Field]) -> dict[str, Any]:
    return check_table(where, table, fields, cls=StudyError)


# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """One swept parameter: its key, its target (``load``, ``config``, ``run``, ``perturb``, or ``effect``: a
    model effect of conex_jsb.effects named ``name``, its one parameter set to the value) and value type."""

    key: str
    target: str
    name: str            # config dotted key, run key or perturbation NAME_UNIT
    vtype: str           # "float" | "str" | "bool"


@dataclass
class Case:
    case_id: int
    params: dict[str, Any]


@dataclass
class Study:
    """A validated study: base configuration pieces, run settings, parameters and metrics."""

    name: str
    description: str
    kind: str
    load: str
    config_path: Path | None
    seed: int
    samples: int
    batch_size: int
    base: dict[str, Any]
    run: dict[str, Any]
    grid: dict[str, list]
    random: dict[str, dict]
    metrics: dict[str, Any]
    params: list[Param]
    config_text: str = ""
    source: str = ""
    # explicit draws (a clearance's quasi-random samples): key -> ``samples`` values, sample j the same at every
    # grid point (common random numbers); a key here is one of ``params``
    draws: dict[str, list] = field(default_factory=dict)

    # -- identity ---------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The validated study as plain data (what a worker needs; no paths that only exist here)."""
        return {"study": {"name": self.name, "description": self.description, "kind": self.kind, "load": self.load,
                          "seed": self.seed, "samples": self.samples, "batch_size": self.batch_size},
                "config_text": self.config_text, "base": self.base, "run": self.run, "grid": self.grid,
                "random": self.random, "metrics": self.metrics, **({"draws": self.draws} if self.draws else {})}

    def fingerprint(self) -> str:
        """A hash of everything that decides the results (not the study's name, description or batch size)."""
        d = self.to_dict()
        for k in ("name", "description", "batch_size"):
            d["study"].pop(k)
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]

    # -- expansion --------------------------------------------------------------------------------------
    def cases(self) -> list[Case]:
        """Every combination of the grid, times ``samples`` seeded draws of the random parameters.
        Deterministic: the same study file gives the same cases on any machine."""
        keys = list(self.grid)
        combos = list(itertools.product(*(self.grid[k] for k in keys))) if keys else [()]
        n = len(combos) * self.samples
        rng = np.random.default_rng(self.seed)
        draws = {k: _draw(rng, k, self.random[k], n) for k in sorted(self.random)}
        out = []
        for i in range(n):
            params = dict(zip(keys, combos[i // self.samples]))
            for k in sorted(self.random):
                params[k] = draws[k][i]
            for k, v in self.draws.items():
                params[k] = v[i % self.samples]
            out.append(Case(i, params))
        return out

    def n_cases(self) -> int:
        n = self.samples
        for v in self.grid.values():
            n *= len(v)
        return n

    # -- one case ----------------------------------------------------------------------------------------
    def case_config(self, case: Case) -> Config:
        """The effective configuration of one case (raises ConfigError on a bad combination)."""
        load = case.params.get("load", self.load)
        overrides = {p.name: case.params[p.key] for p in self.params if p.target == "config"}
        cfg = _load_config_text(load, self.config_text, self.base, overrides)
        effects = [(p.name, case.params[p.key]) for p in self.params if p.target == "effect"]
        if effects:      # a validation report's fitted effects at this case's values (conex_jsb.effects)
            from ..effects import Applied, all_effects, apply_model_effects
            library = {e.name: e for e in all_effects(cfg=cfg)}
            cfg = apply_model_effects(cfg, [Applied(library[name], (float(v),)) for name, v in effects])
        return cfg

    def case_run(self, case: Case) -> dict[str, Any]:
        """Run settings of one case (swept run keys and perturbations applied)."""
        run = copy.deepcopy(self.run)
        for p in self.params:
            if p.target == "run":
                run[p.name] = case.params[p.key]
            elif p.target == "perturb":
                run["perturb"][p.name] = case.params[p.key]
        return run

    def metric_names(self) -> list[str]:
        return list(self.metrics["keep"])


def _draw(rng: np.random.Generator, key: str, d: dict, n: int) -> list:
    dist = d["dist"]
    if dist == "uniform":
        v = rng.uniform(d["low"], d["high"], n)
    elif dist == "loguniform":
        v = np.exp(rng.uniform(math.log(d["low"]), math.log(d["high"]), n))
    elif dist == "normal":
        v = rng.normal(d["mean"], d["std"], n)
        lo, hi = d.get("low", -math.inf), d.get("high", math.inf)
        bad = (v < lo) | (v > hi)
        while bad.any():  # truncation by redrawing (deterministic for a given seed)
            v[bad] = rng.normal(d["mean"], d["std"], int(bad.sum()))
            bad = (v < lo) | (v > hi)
    else:
        idx = rng.integers(0, len(d["values"]), n)
        return [d["values"][i] for i in idx]
    return [float(x) for x in v]


# ----------------------------------------------------------------------------------------------------------
def _load_config_text(load: str, config_text: str, base: Mapping[str, Any], overrides: Mapping[str, Any],
                      name: str = "study.config") -> Config:
    """load_config with an optional partial configuration given as text (so workers need no shared files), named
    ``name`` in its errors."""
    flat = dict(flatten(base))
    flat.update(overrides)
    return load_config(load, name if config_text else None, flat, config_text or None)


def _classify(key: str, kind: str) -> tuple[str, str]:
    if key == "load":
        return "load", "load"
    if key.startswith("run.perturb."):
        if kind not in ("tunnel", "flight"):
            raise StudyError(f"swept key '{key}': kind '{kind}' takes no perturbation")
        return "perturb", key[len("run.perturb."):]
    if key.startswith("run."):
        name = key[4:]
        if name not in RUN_FIELDS[kind] or name == "perturb":
            raise StudyError(f"swept key '{key}' is unknown for kind '{kind}'; allowed run keys: "
                             f"{', '.join('run.' + k for k in RUN_FIELDS[kind] if k != 'perturb')}, "
                             f"run.perturb.NAME_UNIT")
        return "run", name
    return "config", key


def _check_param_value(study_kind: str, key: str, target: str, name: str, value: Any, where: str, load: str,
                       base: Mapping[str, Any]) -> None:
    """Validate one value a parameter can take, with the configuration's or the run schema's rules."""
    if target == "load":
        if value not in LOAD_PRESETS:
            check(f"{where}.load", value, STUDY_FIELDS["load"], cls=StudyError)
    elif target == "run":
        check(f"run.{name}", value, RUN_FIELDS[study_kind][name], cls=StudyError)
    elif target == "perturb":
        check(f"{where}.{key}", value, Field("number"), cls=StudyError)
        _check_perturbation(name, value, f"{where}: key '{key}'")
    else:
        try:
            _load_config_text(load, "", base, {name: value})
        except ConfigError as err:
            raise StudyError(f"{where}: {str(err).replace('override: ', '')}") from None


def _check_perturbation(name: str, value: Any, label: str) -> None:
    from ..sim.run import perturbation    # on use: the run module loads numba's kernels
    try:
        perturbation(name, value)
    except ValueError as err:
        raise StudyError(f"{label}: {err}") from None


def parse_study(data: Mapping[str, Any], base_dir: Path | None = None, source: str = "study") -> Study:
    """Validate a parsed study TOML (a mapping). Raises :class:`StudyError` naming key, value and range."""
    try:
        return _parse(data, base_dir or Path.cwd(), source)
    except StudyError as err:
        raise StudyError(f"{source}: {err}") from None


def _parse(data: Mapping[str, Any], base_dir: Path, source: str) -> Study:
    allowed = ("study", "base", "run", "grid", "random", "metrics")
    for sec in data:
        if sec not in allowed:
            raise StudyError(f"section '[{sec}]' is unknown; allowed sections: {', '.join(allowed)}")
    st = _check_table("study", data.get("study", {}), STUDY_FIELDS)
    kind = st["kind"]
    run = _check_table("run", data.get("run", {}), RUN_FIELDS[kind])
    metrics = _check_table("metrics", data.get("metrics", {}), METRIC_FIELDS)
    if metrics["keep"] is None:
        metrics["keep"] = list(DEFAULT_METRICS[kind])
    check("metrics.keep", metrics["keep"], Field("names", choices=tuple(METRICS)), cls=StudyError)
    for m in metrics["keep"]:
        if kind not in METRICS[m][0]:
            raise StudyError(f"key 'metrics.keep' value {m!r} is not computed by kind '{kind}'; allowed for "
                             f"'{kind}': {', '.join(k for k, v in METRICS.items() if kind in v[0])}")
    for name, value in run.get("perturb", {}).items():
        _check_perturbation(name, value, f"key 'run.perturb.{name}'")
    if kind == "tunnel":
        if run["ramp_end_s"] is None:
            run["ramp_end_s"] = run["duration_s"]
        if run["airspeed_end_kt"] is not None:
            _check_after("run.ramp_end_s", run["ramp_end_s"], "run.ramp_start_s", run["ramp_start_s"])
        if "slack_onset_kt" in metrics["keep"] and run["airspeed_end_kt"] is None:
            raise StudyError("key 'metrics.keep' value 'slack_onset_kt' needs a ramp run: set 'run.airspeed_end_kt'"
                             " (or keep 'static_slack_onset_kt', from the static equilibrium)")
    config_path = None
    if st["config"]:
        config_path = (base_dir / st["config"]).resolve()
        if not config_path.is_file():
            raise StudyError(f"key 'study.config' = {st['config']!r}: file {config_path} does not exist")
    config_text = config_path.read_text(encoding="utf-8") if config_path else ""
    base = data.get("base", {})
    check("base", base, Field("table"), cls=StudyError)
    try:
        _load_config_text(st["load"], config_text, base, {}, st["config"])
    except ConfigError as err:
        msg = str(err)
        raise StudyError(msg if msg.startswith("config file") else f"[base]: {msg.replace('override: ', '')}") from None

    grid, random, params = {}, {}, []
    g = data.get("grid", {})
    r = data.get("random", {})
    for sec, tab in (("grid", g), ("random", r)):
        check(sec, tab, Field("table"), cls=StudyError)
    flat_g = _flatten_params(g)
    flat_r = _flatten_params(r, leaf_tables=True)
    both = set(flat_g) & set(flat_r)
    if both:
        raise StudyError(f"key '{sorted(both)[0]}' is both in [grid] and [random]; sweep it in one of them")
    for key, values in flat_g.items():
        target, name = _classify(key, kind)
        if not isinstance(values, list) or not values:
            raise error(f"grid.{key}", values, "must be a non-empty list", "a list of one value or more", cls=StudyError)
        for v in values:
            _check_param_value(kind, key, target, name, v, f"grid", st["load"], base)
        grid[key] = list(values)
        params.append(Param(key, target, name, _vtype(values[0])))
    for key, d in flat_r.items():
        target, name = _classify(key, kind)
        random[key] = _check_dist(key, d, kind, target, name, st["load"], base)
        params.append(Param(key, target, name, _vtype(random[key].get("values", [0.0])[0])))
    if random and "seed" not in data.get("study", {}):
        raise StudyError("key 'study.seed' is missing; a study with [random] parameters must be seeded "
                         f"(allowed: {STUDY_FIELDS['seed'].allowed()})")
    if not random and st["samples"] != 1:
        raise StudyError(f"key 'study.samples' = {st['samples']} needs [random] parameters to draw; allowed "
                         f"without them: 1")
    study = Study(st["name"], st["description"], kind, st["load"], config_path, st["seed"], st["samples"],
                  st["batch_size"], dict(base), run, grid, random, metrics, params, config_text)
    if study.n_cases() > MAX_CASES:
        raise StudyError(f"the study expands to {study.n_cases()} cases; allowed: at most {MAX_CASES}")
    return study


def _check_after(key: str, value: float, other: str, bound: float) -> None:
    """``key`` = ``value`` must be greater than ``other`` = ``bound`` (a ramp's end, a distribution's high)."""
    if not value > bound:
        raise error(key, value, f"must be greater than '{other}' = {bound!r}", str(Range(bound, INF, False)),
                    cls=StudyError)


def _flatten_params(tab: Mapping[str, Any], leaf_tables: bool = False) -> dict[str, Any]:
    """Keys may be quoted dotted strings or nested tables; a distribution table ({dist = ...}) is a leaf."""
    return flatten(tab, leaf=(lambda v: "dist" in v) if leaf_tables else (lambda v: False))


def _vtype(v: Any) -> str:
    return "bool" if isinstance(v, bool) else "str" if isinstance(v, str) else "float"


def _check_dist(key: str, d: Any, kind: str, target: str, name: str, load: str, base) -> dict:
    where = f"random.{key}"
    if not isinstance(d, Mapping) or "dist" not in d:
        raise error(where, d, "must be a table with 'dist'", f"dist = {', '.join(DISTRIBUTIONS)}", cls=StudyError)
    dist = check(f"{where}.dist", d["dist"], Field("str", choices=tuple(DISTRIBUTIONS)), cls=StudyError)
    need = DISTRIBUTIONS[dist]
    extra_ok = ("low", "high") if dist == "normal" else ()
    known = [f"{where}.{k}" for k in ("dist", *need, *extra_ok)]
    for k in d:
        if f"{where}.{k}" not in known:
            raise unknown(f"{where}.{k}", d[k], known, cls=StudyError)
    for k in need:
        if k not in d:
            raise StudyError(f"key '{where}.{k}' is missing; dist '{dist}' needs {', '.join(need)}")
    out = dict(d)
    if dist == "choice":
        if not isinstance(d["values"], list) or not d["values"]:
            raise error(f"{where}.values", d["values"], "must be a non-empty list", "a list of one value or more",
                        cls=StudyError)
        for v in d["values"]:
            _check_param_value(kind, key, target, name, v, "random", load, base)
        return out
    if target == "load":
        raise StudyError(f"key '{where}': the load preset takes dist 'choice' only")
    for k in need + tuple(k for k in extra_ok if k in d):
        out[k] = check(f"{where}.{k}", d[k], Field("number"), cls=StudyError)
    if dist == "normal":
        check(f"{where}.std", out["std"], Field("number", range=POSITIVE), cls=StudyError)
    if "low" in out and "high" in out:     # a normal's truncation is optional
        _check_after(f"{where}.high", out["high"], f"{where}.low", out["low"])
    if dist == "loguniform":
        check(f"{where}.low", out["low"], Field("number", range=POSITIVE), cls=StudyError)
    for k in ("mean",) if dist == "normal" else ("low", "high"):
        _check_param_value(kind, key, target, name, out[k], "random", load, base)
    return out


def load_study(path: str | Path) -> Study:
    """Read and validate a study file. Raises :class:`StudyError` (a ConfigError) naming file, key and value."""
    path = Path(path)
    data = read_toml(path, "study file", StudyError)
    study = parse_study(data, path.resolve().parent, source=f"study file '{path}'")
    study.source = path.read_text(encoding="utf-8")
    return study
