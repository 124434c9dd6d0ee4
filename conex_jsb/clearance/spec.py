"""Clearance files: what is cleared (the load, its sling, the airspeeds, the control modes), against what
(criteria with limits, units and provenance), under which uncertainty (distributions declared with their
provenance, a validation report's fitted effects with their covariance), at which confidence.

The file (TOML; docs/clearance.md shows an annotated example)::

    [clearance]   name, mode (tunnel | flight), load, config, report, report_uncertainty, airspeeds_kt,
                  control, confidence, exceedance_probability_max, interval, sampling, seed, samples_min,
                  samples_max, batch_size
    [axis]        key, values            optional second axis: a configuration key and its values
    [base]        configuration overrides (as a study's)
    [run]         one run's settings (a study's [run] for the mode, without airspeed_kt and control)
    [metrics]     window_s, settle_s, slack_threshold_lb (a study's [metrics], without keep)
    [criteria.NAME]     limit, unit, provenance
    [uncertain."KEY"]   dist (uniform | loguniform | normal | choice) and its parameters, provenance

Every key is checked with the one schema mechanism (conex_jsb.schema); an error names the key, the value and
what is allowed. The clearance runs as a study (conex_jsb.study): every grid point (axis value, control mode,
airspeed) flies the same quasi-random samples (Sobol or Latin hypercube, scipy.stats.qmc, seeded).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import LOAD_PRESETS, ConfigError, key_field
from ..schema import (FLIGHT_AIRSPEED, INF, LOAD_AIRSPEED, Field, Range, check, check_table, error,
                      read_toml, unknown)
from ..study.spec import (CONTROL_MODES, DISTRIBUTIONS, METRICS, RUN_FIELDS, Param, Study,
                          StudyError, _check_dist, _classify, _flatten_params, parse_study)
from ..units import ALLOWED_UNITS, from_internal, to_internal, unit_kind
from .report_effects import report_uncertainty
from .terms import ClearanceError, Uncertain

MODES = ("tunnel", "flight")
INTERVALS = ("clopper-pearson", "wilson")
SAMPLINGS = ("sobol", "lhs")
REPORT_UNCERTAINTY = ("correlated", "independent", "fixed")
# provenance of a limit or a distribution: the project's kinds (presets/*.toml), then free text
PROVENANCE_KINDS = ("paper", "public", "estimate", "calibrated", "choice", "measured")
DIMENSIONLESS = "1"      # the unit of a fraction
# an untruncated normal must hold this many sigmas within its key's range (beyond: 1.2e-15 of its mass)
NORMAL_TAIL_SIGMA = 8.0


@dataclass(frozen=True)
class Criterion:
    """A metric of conex_jsb.study.metrics against a limit: exceeded when above (``sense`` "max") or below
    ("min") ``limit`` (in the metric's own unit, converted from the file's ``unit`` by units.py)."""

    name: str
    sense: str
    limit: float
    unit: str            # as given in the file
    limit_given: float   # as given in the file
    provenance: str

    def exceeded(self, value: float) -> bool:
        if not math.isfinite(value):
            return True          # a metric the run could not give clears nothing
        return value > self.limit if self.sense == "max" else value < self.limit


# criterion -> (sense, the metric's unit suffix); the metric is the study's metric of that name
CRITERIA = {
    "lco_amplitude_deg": ("max", "deg"),
    "lco_psi_deg": ("max", "deg"),
    "lco_phi_deg": ("max", "deg"),
    "rear_slack_fraction": ("max", DIMENSIONLESS),
    "min_rear_tension_lb": ("min", "lb"),
    "peak_tension_lb": ("max", "lb"),
    "peak_hook_force_g": ("max", "g"),
    "peak_hook_travel_ft": ("max", "ft"),
    "peak_hook_rate_fps": ("max", "fps"),
}
# every run whose status is not "ok" (diverged, tumbled, no equilibrium, error) exceeds: this pseudo-criterion
RUN_FAILED = "run_failed"


def _int(default, low, high) -> Field:
    return Field("int", default, range=Range(low, high))


CLEARANCE_FIELDS = {
    "name": Field("str", "clearance"),
    "description": Field("str", ""),
    "mode": Field("str", "tunnel", choices=MODES),
    "load": Field("str", LOAD_PRESETS[0], choices=LOAD_PRESETS),
    "config": Field("str", ""),
    "report": Field("str", ""),
    "report_uncertainty": Field("str", "correlated", choices=REPORT_UNCERTAINTY,
                                note="the report's fitted effects: their covariance, their variances alone, or "
                                     "their values alone"),
    "airspeeds_kt": Field("list", required=True, min_length=1, order="increasing"),   # item: by mode
    "control": Field("names", [CONTROL_MODES[0]], choices=CONTROL_MODES),
    "confidence": Field("number", 0.95, range=Range(0.5, 1.0, True, False)),
    "exceedance_probability_max": Field("number", 0.05, range=Range(0.0, 1.0, False, False)),
    "interval": Field("str", INTERVALS[0], choices=INTERVALS),
    "sampling": Field("str", SAMPLINGS[0], choices=SAMPLINGS),
    "seed": _int(0, 0, 2 ** 63 - 1),
    "samples_min": _int(16, 1, 65536),
    "samples_max": _int(256, 1, 65536),
    "batch_size": _int(8, 1, 4096),
}
AXIS_FIELDS = {"key": Field("str", required=True),
               "values": Field("list", required=True, min_length=1, item=Field("number"), order="increasing")}
CRITERION_FIELDS = {"limit": Field("number", required=True), "unit": Field("str", required=True),
                    "provenance": Field("str", required=True)}
RUN_KEYS_OF_THE_CLEARANCE = ("airspeed_kt", "control")


@dataclass
class Clearance:
    name: str
    description: str
    mode: str
    load: str
    airspeeds_kt: list[float]
    control: list[str]
    axis_key: str | None
    axis_values: list
    criteria: list[Criterion]
    uncertain: list[Uncertain]
    confidence: float
    p_max: float
    interval: str
    sampling: str
    seed: int
    samples_min: int
    samples_max: int
    study: Study                       # every run: grid (axis, control, airspeed) x samples, draws set
    samples: np.ndarray                # samples x uncertain: the values drawn (the inputs, not their overrides)
    report: dict = field(default_factory=dict)   # the validation report's summary (path, run, effects carried)
    source: str = ""

    @property
    def deterministic(self) -> bool:
        return not self.uncertain

    def fingerprint(self) -> str:
        """What decides the envelope: the study's runs and the decision rule."""
        d = {"study": self.study.fingerprint(), "criteria": [c.__dict__ for c in self.criteria],
             "confidence": self.confidence, "p_max": self.p_max, "interval": self.interval,
             "samples_min": self.samples_min}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------------------------
def _provenance(dotted: str, value: Any) -> str:
    text = check(dotted, value, Field("str"), cls=ClearanceError)
    if text.split(":")[0].split(",")[0].strip() not in PROVENANCE_KINDS:
        raise error(dotted, value, "does not say where the value comes from",
                    f"'KIND: how', KIND one of {', '.join(PROVENANCE_KINDS)}", cls=ClearanceError)
    return text


def _criterion(name: str, tab: Any, kind: str) -> Criterion:
    where = f"criteria.{name}"
    if name not in CRITERIA:
        raise unknown(where, tab, [f"criteria.{c}" for c in CRITERIA], cls=ClearanceError)
    if kind not in METRICS[name][0]:
        raise ClearanceError(f"key '{where}': mode '{kind}' does not compute it; allowed in '{kind}': "
                             f"{', '.join(c for c in CRITERIA if kind in METRICS[c][0])}")
    sense, metric_unit = CRITERIA[name]
    units = ((DIMENSIONLESS,) if metric_unit == DIMENSIONLESS
             else tuple(u for u in ALLOWED_UNITS if unit_kind(u) == unit_kind(metric_unit)))
    c = check_table(where, tab, {**CRITERION_FIELDS, "unit": Field("str", required=True, choices=units)},
                    cls=ClearanceError)
    unit = c["unit"]
    limit = c["limit"] if unit == DIMENSIONLESS else float(from_internal(to_internal(c["limit"], unit), metric_unit))
    if metric_unit == DIMENSIONLESS:
        check(f"{where}.limit", c["limit"], Field("number", range=Range(0.0, 1.0)), cls=ClearanceError)
    return Criterion(name, sense, float(limit), unit, c["limit"], _provenance(f"{where}.provenance", c["provenance"]))


def _support(key: str, target: str, name: str, kind: str, load: str) -> Range:
    """The values a swept key may take: the configuration key's range or the run setting's."""
    if target == "config":
        try:
            return key_field(key, load).range
        except ConfigError as err:
            raise ClearanceError(f"[uncertain]: {err}") from None
    if target == "run":
        return RUN_FIELDS[kind][name].range
    return Range()


def _uncertain(key: str, d: Any, kind: str, load: str, base: Mapping[str, Any]) -> Uncertain:
    where = f"uncertain.{key}"
    if not isinstance(d, Mapping):
        raise error(where, d, "must be a table", f"dist = {', '.join(DISTRIBUTIONS)} with provenance",
                    cls=ClearanceError)
    if "provenance" not in d:
        raise ClearanceError(f"key '{where}.provenance' is missing; a distribution says where it comes from "
                             f"('KIND: how', KIND one of {', '.join(PROVENANCE_KINDS)})")
    prov = _provenance(f"{where}.provenance", d["provenance"])
    target, name = _classify(key, kind)
    if target == "load":
        raise ClearanceError(f"key '{where}': the load preset is not an uncertain value; clear each load")
    dist = {k: v for k, v in d.items() if k != "provenance"}
    rng = _support(key, target, name, kind, load)
    for end in ("low", "high", "mean"):      # the distribution within the key's range, named by its own key
        v = dist.get(end)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v not in rng:
            raise error(f"{where}.{end}", v, f"is outside the range of '{key}'", str(rng), cls=ClearanceError)
    try:
        out = _check_dist(key, dist, kind, target, name, load, base)
    except StudyError as err:
        raise ClearanceError(str(err).replace("key 'random.", "key 'uncertain.")
                             .replace("random: ", "uncertain: ")) from None
    if out["dist"] == "normal":          # the normal's tails (NORMAL_TAIL_SIGMA) must stay within the key's range
        reach = NORMAL_TAIL_SIGMA * out["std"]
        for end, inside in (("low", out["mean"] - reach in rng), ("high", out["mean"] + reach in rng)):
            if not inside and end not in out:
                raise ClearanceError(f"key '{where}.{end}' is missing: a normal distribution reaches beyond "
                                     f"'{key}''s range {rng}; truncate it within the range")
    return Uncertain(key, out, prov, "spec", (rng.lo, rng.hi))


# ----------------------------------------------------------------------------------------------------------
def _quantile(d: dict, u: np.ndarray) -> np.ndarray | list:
    """Values of distribution ``d`` at the unit-cube coordinates ``u`` (its inverse CDF)."""
    from scipy.stats import norm
    dist = d["dist"]
    if dist == "uniform":
        return d["low"] + u * (d["high"] - d["low"])
    if dist == "loguniform":
        return np.exp(math.log(d["low"]) + u * (math.log(d["high"]) - math.log(d["low"])))
    if dist == "normal":           # truncated to [low, high] exactly: the inverse CDF over the kept mass
        a = norm.cdf((d.get("low", -INF) - d["mean"]) / d["std"])
        b = norm.cdf((d.get("high", INF) - d["mean"]) / d["std"])
        return d["mean"] + d["std"] * norm.ppf(a + u * (b - a))
    values = d["values"]
    return [values[min(int(x * len(values)), len(values) - 1)] for x in u]


def unit_samples(sampling: str, n_dims: int, n: int, seed: int) -> np.ndarray:
    """``n`` points of the ``n_dims``-cube, seeded: scrambled Sobol (any prefix of 2^k points balanced; the
    sequential rounds take prefixes) or a Latin hypercube (its rows in random order: a prefix is a random
    sample)."""
    from scipy.stats import qmc
    if n_dims == 0:
        return np.zeros((n, 0))
    if sampling == "sobol":
        m = max(0, math.ceil(math.log2(n)))
        return qmc.Sobol(n_dims, scramble=True, seed=seed).random_base2(m)[:n]
    return qmc.LatinHypercube(n_dims, seed=seed).random(n)


def draw(uncertain: list[Uncertain], u: np.ndarray, correlation: np.ndarray | None) -> np.ndarray:
    """The samples (rows) of every uncertain input (columns) at the unit-cube points ``u``. The report's
    effects (``source`` "report") are jointly normal: ``mean + L z`` with ``L L^T`` their covariance
    (``correlation`` scaled by the 1-sigmas; the identity when taken independent), ``z = Phi^-1(u)``, clipped
    to each effect's bounds; the others each by their own inverse CDF."""
    from scipy.stats import norm
    out = np.empty(u.shape, dtype=object)
    rep = [i for i, q in enumerate(uncertain) if q.source == "report"]
    for i, q in enumerate(uncertain):
        if q.source != "report":
            out[:, i] = list(_quantile(q.dist, u[:, i]))
    if rep:
        sd = np.array([uncertain[i].dist["std"] for i in rep])
        mean = np.array([uncertain[i].dist["mean"] for i in rep])
        corr = np.eye(len(rep)) if correlation is None else correlation
        chol = np.linalg.cholesky(corr * np.outer(sd, sd))
        x = mean + norm.ppf(u[:, rep]) @ chol.T
        for j, i in enumerate(rep):
            lo, hi = uncertain[i].bounds
            out[:, i] = np.clip(x[:, j], lo, hi)
    return out


# ----------------------------------------------------------------------------------------------------------
def parse_clearance(data: Mapping[str, Any], base_dir: Path | None = None, source: str = "clearance") -> Clearance:
    """Validate a parsed clearance TOML. Raises :class:`ClearanceError` naming the key, the value and the range."""
    try:
        return _parse(data, base_dir or Path.cwd(), source)
    except ClearanceError as err:
        raise ClearanceError(f"{source}: {err}") from None
    except StudyError as err:   # a study key (base, run, metrics, axis): the study's message, in this file's names
        text = str(err).split(": ", 1)[-1] if str(err).startswith(source) else str(err)
        for study_name, name in (("'study.kind'", "'clearance.mode'"), ("'study.", "'clearance."), ("grid: ", "axis.values: ")):
            text = text.replace(study_name, name)
        raise ClearanceError(f"{source}: {text}") from None


def _parse(data: Mapping[str, Any], base_dir: Path, source: str) -> Clearance:
    allowed = ("clearance", "axis", "base", "run", "metrics", "criteria", "uncertain")
    for sec in data:
        if sec not in allowed:
            raise ClearanceError(f"section '[{sec}]' is unknown; allowed sections: {', '.join(allowed)}")
    if "clearance" not in data:
        raise ClearanceError("section '[clearance]' is missing; it names the load, the airspeeds and the criteria")
    c = check_table("clearance", data["clearance"], CLEARANCE_FIELDS, cls=ClearanceError)
    kind = c["mode"]
    c["airspeeds_kt"] = check("clearance.airspeeds_kt", c["airspeeds_kt"],
                              Field("list", item=LOAD_AIRSPEED if kind == "tunnel" else FLIGHT_AIRSPEED,
                                    min_length=1, order="increasing"), cls=ClearanceError)
    if c["samples_max"] < c["samples_min"]:
        raise error("clearance.samples_max", c["samples_max"], f"is below clearance.samples_min = "
                    f"{c['samples_min']}", f"integers in [{c['samples_min']}, 65536]", cls=ClearanceError)
    if not c["control"]:
        raise error("clearance.control", [], "is empty", ", ".join(CONTROL_MODES), cls=ClearanceError)
    run = dict(data.get("run", {}))
    check("run", run, Field("table"), cls=ClearanceError)
    for k in RUN_KEYS_OF_THE_CLEARANCE:
        if k in run:
            raise ClearanceError(f"key 'run.{k}' = {run[k]!r} is the clearance's own axis; give it in "
                                 f"'clearance.{'airspeeds_kt' if k == 'airspeed_kt' else 'control'}'")
    metrics = dict(data.get("metrics", {}))
    check("metrics", metrics, Field("table"), cls=ClearanceError)
    if "keep" in metrics:
        raise ClearanceError("key 'metrics.keep' is the clearance's: the criteria name the metrics")
    crit_tab = data.get("criteria", {})
    check("criteria", crit_tab, Field("table"), cls=ClearanceError)
    if not crit_tab:
        raise ClearanceError(f"section '[criteria]' is empty; allowed criteria: {', '.join(CRITERIA)}")
    criteria = [_criterion(n, t, kind) for n, t in crit_tab.items()]
    base = data.get("base", {})
    check("base", base, Field("table"), cls=ClearanceError)

    grid: dict[str, list] = {}
    axis_key, axis_values = None, []
    if "axis" in data:
        ax = check_table("axis", data["axis"], AXIS_FIELDS, cls=ClearanceError)
        axis_key, axis_values = ax["key"], ax["values"]
        target, _ = _classify(axis_key, kind)
        if target != "config":
            raise error("axis.key", axis_key, "is not a configuration key", "a key of `conex-jsb config show`, "
                        "e.g. load.weight_lb, rig.cable_length_ft", cls=ClearanceError)
        grid[axis_key] = list(axis_values)
    grid["run.control"] = list(c["control"])
    grid["run.airspeed_kt"] = list(c["airspeeds_kt"])
    study_data = {"study": {"name": c["name"], "description": c["description"], "kind": kind, "load": c["load"],
                            "config": c["config"], "seed": c["seed"], "batch_size": c["batch_size"]},
                  "base": base, "run": run, "grid": grid,
                  "metrics": {**metrics, "keep": [cr.name for cr in criteria]}}
    study = parse_study(study_data, base_dir, source)

    unc_tab = data.get("uncertain", {})
    check("uncertain", unc_tab, Field("table"), cls=ClearanceError)
    uncertain = [_uncertain(k, d, kind, c["load"], base) for k, d in _flatten_params(unc_tab, leaf_tables=True).items()]
    for q in uncertain:
        if q.key == axis_key:
            raise ClearanceError(f"key 'uncertain.{q.key}' is also the second axis 'axis.key'; it is one or the other")
    report, correlation, effects = {}, None, []
    if c["report"]:
        report, rep_unc, correlation, effects = report_uncertainty(base_dir / c["report"], c["report"], study,
                                                                  c["report_uncertainty"])
        # the report's columns follow the file's own uncertain inputs
        effects = [(e, None if col is None else col + len(uncertain), v) for e, col, v in effects]
        uncertain += rep_unc

    n = 1 if not uncertain else c["samples_max"]
    u = unit_samples(c["sampling"], len(uncertain), n, c["seed"])
    values = draw(uncertain, u, correlation)
    study.samples = n
    study.draws, study.params = _draws(study, uncertain, values, effects, kind)
    return Clearance(c["name"], c["description"], kind, c["load"], c["airspeeds_kt"], c["control"], axis_key,
                     axis_values, criteria, uncertain, c["confidence"], c["exceedance_probability_max"],
                     c["interval"], c["sampling"], c["seed"], min(c["samples_min"], n), n, study, values, report)


def _draws(study: Study, uncertain: list[Uncertain], values: np.ndarray, effects: list, kind: str
           ) -> tuple[dict[str, list], list[Param]]:
    """The study's explicit draws and the parameters they set: each spec key's values as drawn; each report
    effect's parameter as drawn (or fixed), applied by the run to its case's configuration (Param target
    ``effect``). ``effects``: (effect, column of ``uncertain`` or None, value when fixed)."""
    draws: dict[str, list] = {}
    params = list(study.params)
    for i, q in enumerate(uncertain):
        if q.source == "spec":
            draws[q.key] = [v if isinstance(v, str) else float(v) for v in values[:, i]]
            target, name = _classify(q.key, kind)
            params.append(Param(q.key, target, name, "str" if isinstance(values[0, i], str) else "float"))
    for e, col, fixed in effects:
        key = f"{e.name}.{e.parameters[0].name}"
        draws[key] = [float(fixed)] * values.shape[0] if col is None else [float(v) for v in values[:, col]]
        params.append(Param(key, "effect", e.name, "float"))
    return draws, params


def load_clearance(path: str | Path) -> Clearance:
    """Read and validate a clearance file. Raises :class:`ClearanceError` (a ConfigError: exit 2 on the
    command line) naming the file, the key and the value."""
    path = Path(path)
    data = read_toml(path, "clearance file", ClearanceError)
    cl = parse_clearance(data, path.resolve().parent, source=f"clearance file '{path}'")
    cl.source = path.read_text(encoding="utf-8")
    cl.study.source = cl.source
    return cl
