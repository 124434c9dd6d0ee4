"""A validation report's fitted effects as the clearance's uncertain inputs.

``conex-jsb validate --json`` reports each model effect it added with its value, its 1-sigma and its
correlations with the other effects added (the sandwich covariance of the output-error fit,
conex_jsb.validation.intervals), and the joint ``covariance`` matrix. The clearance flies the augmented model:
the declared load with those effects, their values drawn jointly normal from that covariance
(``report_uncertainty = "correlated"``), from their variances alone (``"independent"``) or fixed at the fitted
values (``"fixed"``). Effects that act on the instruments or on the measured inputs (sensor, input) change what
was recorded, not the load: they are listed, not carried.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..study.spec import Study, _load_config_text
from .terms import ClearanceError, Uncertain


def _err(path: str, problem: str):
    return ClearanceError(f"key 'clearance.report' = {path!r} {problem}")


def read_report(path: Path, given: str) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _err(given, f"does not exist ({path}); allowed: a `conex-jsb validate --json` report") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise _err(given, f"is not a JSON report ({err}); allowed: a `conex-jsb validate --json` report") from None


def report_uncertainty(path: Path, given: str, study: Study, how: str):
    """(summary, uncertain inputs, their correlation matrix or None, effects as (effect, column, fixed value)).
    Refuses a report of another load (its declared preset, cable or aero model differ from the clearance's)."""
    from ..effects import all_effects
    rep = read_report(path, given)
    if not isinstance(rep, dict) or "effects_added" not in rep or "declared" not in rep:
        raise _err(given, "holds no 'effects_added' and 'declared'; allowed: a `conex-jsb validate --json` report")
    cfg = _load_config_text(study.load, study.config_text, study.base, {})
    decl = rep["declared"]
    mine = {"load": cfg.load_name, "cable_model": list(cfg.cable.model), "aero_model": cfg.aero.model}
    for k, v in mine.items():
        if decl.get(k) != v:
            raise _err(given, f"is a report of another load ({k} {decl.get(k)!r}); this clearance flies {k} {v!r}: "
                              f"allowed: a report whose declared {k} is {v!r}")
    library = {e.name: e for e in all_effects(cfg=cfg)}
    carried, not_carried, uncertain, effects = [], [], [], []
    for e in rep["effects_added"]:
        name = e.get("name")
        if e.get("place") != "model":
            not_carried.append({"name": name, "place": e.get("place"),
                                "why": "changes what the instruments recorded, not the load"})
            continue
        if name not in library:
            raise _err(given, f"adds effect {name!r}, which the library does not hold; allowed: "
                              f"{', '.join(sorted(n for n, x in library.items() if x.place == 'model'))}")
        effect = library[name]
        ((pname, par),) = e["parameters"].items()
        std = par.get("std")
        if how != "fixed" and not (isinstance(std, (int, float)) and math.isfinite(std) and std > 0):
            raise _err(given, f"gives effect {name!r} no finite 1-sigma ({std!r}); allowed with it: "
                              f"report_uncertainty = 'fixed'")
        p = effect.parameters[0]
        key = f"{name}.{pname}"
        carried.append({"name": name, "parameter": pname, "value": par["value"], "std": std, "key": key})
        if how == "fixed":
            effects.append((effect, None, float(par["value"])))
            continue
        effects.append((effect, len(uncertain), None))
        uncertain.append(Uncertain(key, {"dist": "normal", "mean": float(par["value"]), "std": float(std)},
                                   f"measured: {rep.get('run', '?')} (validate: fitted, 1-sigma of the sandwich "
                                   f"covariance)", "report", (p.lower, p.upper)))
    corr = None
    if how == "correlated" and uncertain:
        corr = correlation_matrix(rep, [c for c in carried], given)
    summary = {"path": str(path), "run": rep.get("run"), "declared": decl, "uncertainty": how,
               "carried": carried, "not_carried": not_carried,
               "correlation": None if corr is None else corr.tolist()}
    return summary, uncertain, corr, effects


def correlation_matrix(rep: dict, carried: list[dict], given: str) -> np.ndarray:
    """The carried effects' correlation: from the report's ``covariance`` when it has one, else from each
    effect's ``correlation`` entries (the same numbers, per pair). Must be symmetric positive definite."""
    names = [c["name"] for c in carried]
    m = len(names)
    corr = np.eye(m)
    cov = rep.get("covariance")
    if cov and all(isinstance(x, (int, float)) for row in cov["matrix"] for x in row):
        idx = {n: i for i, n in enumerate(cov["effects"])}
        mat = np.asarray(cov["matrix"], dtype=float)
        for a in range(m):
            for b in range(m):
                i, j = idx[names[a]], idx[names[b]]
                corr[a, b] = mat[i, j] / math.sqrt(mat[i, i] * mat[j, j])
    else:
        by_name = {e["name"]: e.get("correlation", {}) for e in rep["effects_added"]}
        for a in range(m):
            for b in range(m):
                if a != b:
                    corr[a, b] = float(by_name[names[a]].get(names[b], 0.0))
    if not np.allclose(corr, corr.T, atol=1e-9) or np.min(np.linalg.eigvalsh(corr)) <= 0:
        raise _err(given, "gives a correlation of its effects that is not symmetric positive definite; allowed: "
                          "report_uncertainty = 'independent' or 'fixed'")
    return corr
