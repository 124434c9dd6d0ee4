"""The validation report: error before and after, the effects added with uncertainty, the verdict.

:func:`validate` is the library entry point (reads one run, attributes, returns the report dict);
:func:`write_json` / :func:`write_html` put it on disk. The HTML shows time overlays, frequency-response
overlays and the residual spectrum, before and after.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..effects.instruments import is_flight, resolution
from ..htmlpage import esc as _esc, page, png_img as _img
from ..outfile import json_safe
from ..units import from_internal
from ..runfile import QUANTITIES
from .attribution import STAND_IN_AIC_MARGIN, Attribution, Settings, attribute
from .measured import PreparedRun, prepare
from .proposal import TRAJECTORY
from .residuals import (channel_errors, correlations, display_name, dominant_line, frequency_errors, main_lobe_rad_s,
                        periodogram)

NO_EFFECT = "no significant missing effect"


def _residual_summary(run: PreparedRun, pred: Mapping[str, np.ndarray], channels, band: float, alpha: float) -> dict:
    """Per channel: the residual's most line-like periodogram bin, its p-value, and whether it is periodic at
    the false-alarm probability ``alpha`` shared (Bonferroni) over every bin tested on every channel and at
    least as large as the channel's instrument resolves (a smaller line is no finding)."""
    out, lines = {}, {}
    resid = {q: run.channels[q] - pred[q] for q in channels}
    for q, e in resid.items():
        lines[q] = dominant_line(*periodogram(run.t_s, e, band))
    tests = max(sum(v["tests"] for v in lines.values()), 1)
    for q, e in resid.items():
        line = lines[q]
        corr = correlations(e, {k: v for k, v in run.channels.items() if k != q})
        top = sorted(corr.items(), key=lambda kv: -abs(kv[1]))[:3]
        size = line_size(run.t_s, e, run.channels[q], line["omega_rad_s"])
        unit = QUANTITIES[q][1]
        resolved = bool(size["rms"] >= resolution(run.cfg, q)) if math.isfinite(size["rms"]) else False
        out[display_name(q)] = {"dominant_omega_rad_s": line["omega_rad_s"], "peak_to_median": line["peak_to_median"],
                                "line_p_value": line["p_value"],
                                "line_rms": float(from_internal(size["rms"], unit)), "line_unit": unit,
                                "line_share_of_residual_variance": size["share_residual"],
                                "line_share_of_channel_variance": size["share_channel"],
                                "line_resolved": resolved,
                                "periodic": bool(line["p_value"] < alpha / tests) and resolved,
                                "correlation_top": {display_name(k) if k in QUANTITIES else k: v for k, v in top}}
    return out


def line_size(t_s, e: np.ndarray, y: np.ndarray, omega_rad_s: float) -> dict:
    """A residual line's size: the rms of the sinusoid at ``omega_rad_s`` fitted to the residual ``e`` (least
    squares, sine and cosine), and its share of the residual's and of the measured channel's variance."""
    nan = {"rms": float("nan"), "share_residual": float("nan"), "share_channel": float("nan")}
    if not (omega_rad_s is not None and math.isfinite(omega_rad_s)):
        return nan
    tt = np.asarray(t_s, float) - float(t_s[0])
    a = np.column_stack([np.sin(omega_rad_s * tt), np.cos(omega_rad_s * tt), np.ones_like(tt)])
    c, *_ = np.linalg.lstsq(a, e, rcond=None)
    fit = a[:, :2] @ c[:2]
    var_l = float(np.mean(fit * fit))
    var_e, var_y = float(np.var(e)), float(np.var(y))
    return {"rms": math.sqrt(var_l), "share_residual": var_l / var_e if var_e > 0 else float("nan"),
            "share_channel": var_l / var_y if var_y > 0 else float("nan")}


def line_groups(omega_rad_s: Mapping[str, float], lobe_rad_s: float) -> list[tuple[float, list[str]]]:
    """Channels grouped by their residual line's frequency: lines within ``lobe_rad_s`` of the group's lowest
    (the Hann main lobe's half-width, 2 bins) are one line. (median frequency, channels) per group, the group of
    most channels first."""
    groups: list[list[str]] = []
    for k in sorted(omega_rad_s, key=omega_rad_s.get):
        if groups and omega_rad_s[k] - omega_rad_s[groups[-1][0]] <= lobe_rad_s:
            groups[-1].append(k)
        else:
            groups.append([k])
    out = [(float(np.median([omega_rad_s[k] for k in g])), [k for k in omega_rad_s if k in g]) for g in groups]
    return sorted(out, key=lambda wg: -len(wg[1]))


def _line_phrase(resid: Mapping[str, dict], periodic: list[str]) -> str:
    """'largest: psi_deg 0.1 deg rms, 0.03 % of the channel's variance, 40 % of its residual's'."""
    k = max(periodic, key=lambda c: resid[c]["line_share_of_channel_variance"]
            if math.isfinite(resid[c]["line_share_of_channel_variance"]) else -1.0)
    d = resid[k]
    return (f" (largest: {k} {d['line_rms']:.3g} {d['line_unit']} rms, {100 * d['line_share_of_channel_variance']:.2g} % "
            f"of the channel's variance, {100 * d['line_share_of_residual_variance']:.2g} % of its residual's)")


def _input_name(run: PreparedRun) -> str | None:
    """The run's hook input: the measured forward hook position, else the command; None without either."""
    return next((q for q in ("y_hook_fwd", "y_cmd") if q in run.channels), None)


def lco_summary(run: PreparedRun, att: Attribution, window_s: float) -> dict | None:
    """Limit-cycle metrics (conex_jsb.analysis.lco) over the run's last ``window_s``, measured against the
    declared and the augmented replays: a self-sustained oscillation the declared model misses shows as a
    measured amplitude the baseline does not reproduce. ``input_free``: the recorded command is constant there
    (the oscillation is then the load's own, not the response to the input)."""
    from ..analysis.lco import lco_analysis
    if any(q not in run.channels for q in ("phi", "theta", "psi")):
        return None
    out: dict[str, Any] = {"window_s": float(window_s)}
    try:
        for key, ch in (("measured", run.channels), ("baseline", att.baseline.channels), ("final", att.final.channels)):
            r = lco_analysis(run.t_s, {q: np.asarray(ch[q]) for q in ("phi", "theta", "psi")}, window_s)
            out[key] = {"amplitude_deg": {display_name(q): v for q, v in r.amplitude_deg.items()},
                        "frequency_rad_s": r.lco_frequency_rad_s, "roll_yaw_phase_deg": r.roll_yaw_phase_deg}
    except ValueError:
        return None
    sel = run.t_s >= run.t_s[-1] - window_s
    u = run.channels.get("y_cmd")
    out["input_free"] = bool(u is not None and np.ptp(u[sel]) <= 1e-9 * max(np.ptp(u), 1e-300))
    return out


def library_gaps(att: Attribution, min_cut: float) -> list[str]:
    """Signs that the library does not hold the effect: a candidate that explains much but stops on a bound of
    its parameter, a library effect that a proposed term outranks, several accepted effects that each explain
    little, or several significant but small candidates at the last step."""
    out = []
    for i, st in enumerate(att.steps):
        for f in st.candidates[:3]:
            if f.reason.startswith("fit stopped on a parameter bound") and f.cost_reduction >= min_cut:
                p = f.effect.parameters[0]
                out.append(f"step {i + 1}: {f.name} would cut the weighted cost by {100 * f.cost_reduction:.0f} % but "
                           f"stops on its bound ({p.name} = {f.values[0]:.4g}, allowed [{p.lower:g}, {p.upper:g}])")
            elif f.reason.startswith("passes, but a term outside"):
                out.append(f"step {i + 1}: {f.name} (cut {100 * f.cost_reduction:.0f} %) is outranked by a term "
                           f"outside the library and was not added")
    small = [st.accepted for st in att.steps if st.accepted is not None and st.accepted.cost_reduction < 2 * min_cut]
    if len(small) >= 2:
        out.append(f"{len(small)} accepted effects each cut less than {200 * min_cut:.0f} % "
                   f"({', '.join(f.name for f in small)})")
    if att.steps:
        weak = [f for f in att.steps[-1].candidates if f.reason.startswith("significant but small")]
        if len(weak) >= 3:
            out.append(f"{len(weak)} candidates at the last step are significant but each explains little "
                       f"({', '.join(f.name for f in weak[:4])})")
    return out


def _rivals(step) -> list[dict[str, Any]]:
    """The step's other candidates that pass every test and rank within ``STAND_IN_AIC_MARGIN`` of the one added
    (AIC): the record holds about as much support for them (e.g. on a steady flight a constant aircraft pitch
    error and a rear hook station higher or lower tilt the hook line alike)."""
    best = step.accepted
    return [{"name": f.name, "parameters": f.effect.describe(f.values), "aic": f.aic} for f in step.candidates
            if f is not best and f.reason == "passes" and f.aic - best.aic < STAND_IN_AIC_MARGIN]


def build_report(run: PreparedRun, att: Attribution) -> dict[str, Any]:
    s = run.cfg.section("validation")
    band, alpha = float(s["spectrum_band_max_rad_s"]), float(s["false_alarm_probability"])
    channels = list(att.final.channels)
    u = run.channels.get(_input_name(run))   # None without an input
    floor = {q: resolution(run.cfg, q) for q in channels}      # a channel that never moves: NRMS over this
    base_err = channel_errors(run.channels, att.baseline.channels, channels, floor)
    final_err = channel_errors(run.channels, att.final.channels, channels, floor)
    added = []
    accepted = {st.accepted.name: st.accepted for st in att.steps if st.accepted is not None}
    rivals = {st.accepted.name: _rivals(st) for st in att.steps if st.accepted is not None}
    for a, unc in zip(att.applied, att.uncertainty):
        f = accepted[a.name]
        added.append({"name": f.name, "description": f.effect.description, "place": f.effect.place,
                      "about_as_well_explained_by": rivals[a.name],
                      "parameters": {unc["parameter"]: {"value": float(unc["value"]), "std": unc["std"],
                                                        "ci95": unc["ci95"]}},   # the joint refit's value
                      "improvement": {"robust_statistic": f.lr, "dof": f.dof, "p_value": f.p_value, "aic": f.aic,
                                      "weighted_cost_reduction": f.cost_reduction,
                                      "rms_reduction": {display_name(q): r for q, r in f.rms_reduction.items()}},
                      "uncertainty_note": (f"1-sigma from the sandwich covariance of the output-error fit, with the "
                                           f"long-run (colour and cross-channel) covariance of the residuals "
                                           f"measured on this run; {unc['colour_inflation']:.1f}x the white-noise "
                                           f"estimate ({unc['white_noise_std']:.2g})"),
                      "correlation": unc["correlation"]})
    steps = []
    for i, st in enumerate(att.steps):
        steps.append({"step": i + 1, "candidates": [
            {"name": f.name, "parameters": f.effect.describe(f.values), "aic": f.aic, "robust_statistic": f.lr,
             "dof": f.dof, "p_value": f.p_value, "weighted_cost_reduction": f.cost_reduction,
             "best_rms_reduction": max(f.rms_reduction.values()) if f.rms_reduction else 0.0,
             "at_bound": f.at_bound, "decision": "added" if f.accepted else f.reason, "replays": f.evaluations}
            for f in st.candidates]})
    fr_cache: dict = {}
    # the full curves are kept on the attribution for the HTML (each is a set of composite-window FRFs)
    freq = {k: frequency_errors(run.t_s, u, run.channels, pred.channels, channels, fr_cache)
            for k, pred in (("baseline", att.baseline), ("final", att.final))}
    att.frequency_curves = freq
    resid_before = _residual_summary(run, att.baseline.channels, channels, band, alpha)
    resid_after = _residual_summary(run, att.final.channels, channels, band, alpha)
    periodic = [k for k, v in resid_after.items() if v["periodic"]]
    if added:
        verdict = "missing effect(s) found: " + ", ".join(
            f"{e['name']} (" + ", ".join(f"{k} = {d['value']:.4g} +- {d['std']:.2g}" for k, d in e["parameters"].items())
            + ")" for e in added)
        for e in added:
            if e["about_as_well_explained_by"]:
                verdict += (f"; {e['name']} is about as well explained on this record by "
                            + ", ".join(f"{r['name']} (AIC {r['aic']:.1f} against {e['improvement']['aic']:.1f})"
                                        for r in e["about_as_well_explained_by"]) + ": the record does not tell them apart")
    else:
        verdict = NO_EFFECT + (" from the library" if periodic else "")
    if periodic:
        groups = line_groups({k: resid_after[k]["dominant_omega_rad_s"] for k in periodic}, main_lobe_rad_s(run.t_s))
        verdict += ("; an unexplained periodic residual remains "
                    + "; ".join(f"near {w:.2f} rad/s in {', '.join(ks)}" for w, ks in groups)
                    + _line_phrase(resid_after, periodic))
    proposed = []
    for t in att.proposed:
        d = {k: v for k, v in t.items() if k != TRAJECTORY}   # the trajectories are for the HTML's figures
        d["improvement"] = {display_name(q): v for q, v in t["improvement"].items()}
        proposed.append(d)
    signs = library_gaps(att, float(s["min_cost_reduction_fraction"]))
    if proposed:
        parts = []
        for d in proposed:
            c = d["coefficient"]
            parts.append(f"{d['axis']} = ({c['value']:.4g} +- {c['std']:.2g}) {d['regressor']} (cuts the weighted cost "
                         f"by {100 * d['weighted_cost_reduction']:.0f} %)")
        verdict += "; proposed term(s) outside the library, not added to the model: " + "; ".join(parts)
    if signs:
        verdict += "; signs that the library does not hold the effect: " + "; ".join(signs)
    return {
        "run": str(run.source), "duration_s": run.duration_s, "notes": run.notes,
        "declared": {"load": run.cfg.load_name, "cable_model": list(run.cfg.cable.model), "aero_model": run.cfg.aero.model},
        "channels": [display_name(q) for q in channels],
        "baseline": base_err, "effects_added": added, "covariance": _covariance(added),
        "effects_removed": att.removed, "final": final_err,
        "verdict": verdict,
        "frequency": {k: _strip_curves(v) for k, v in freq.items()},
        "residual": {"baseline": resid_before, "final": resid_after},
        "lco": lco_summary(run, att, float(s["lco_window_s"])),
        "effective_samples": {display_name(q): v for q, v in att.n_eff_final.items()},
        "steps": steps,
        "proposed_terms": proposed,
        "proposal_ranking": att.proposal_ranking,
        "library_gaps": signs,
    }


def _covariance(added: list[dict]) -> dict | None:
    """The joint covariance of the added effects' parameters (their 1-sigmas and correlations), for what
    carries the fit's uncertainty on (a clearance draws them jointly from it); None when nothing was added."""
    if not added:
        return None
    names = [e["name"] for e in added]
    sd = [next(iter(e["parameters"].values()))["std"] for e in added]
    matrix = [[sd[i] * sd[j] * (1.0 if i == j else added[i]["correlation"].get(names[j], 0.0))
               for j in range(len(added))] for i in range(len(added))]
    return {"effects": names, "parameters": [next(iter(e["parameters"])) for e in added], "matrix": matrix}


def _strip_curves(freq: dict) -> dict:
    return {k: {"cifer_j": v["cifer_j"]} for k, v in freq.items()}


def validate(path: str | Path, overrides: Mapping[str, Any] | None = None, effects=None, progress=None
             ) -> tuple[dict[str, Any], PreparedRun, Attribution]:
    """Read a measured run, replay, attribute, and build the report."""
    run = prepare(path, overrides)
    if effects is not None:   # names resolve against this run's instrument groups
        from ..effects import by_name
        effects = [by_name(e, groups=run.instruments) if isinstance(e, str) else e for e in effects]
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), effects, progress,
                    run.instruments, run.hook_stations_b_ft)
    return build_report(run, att), run, att


_json_safe = json_safe   # one implementation: conex_jsb.outfile


def write_json(report: Mapping[str, Any], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_json_safe(report), indent=2, allow_nan=False), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------------------------
# The HTML report: one self-contained file (figures embedded as base64 PNG, conex_jsb.validation.figures)

def number_text(v, spec: str = ".3g", missing: str = "n/a") -> str:
    """A number for the HTML and the command's table; ``missing`` (never 'nan') when absent or not finite."""
    if v is None or isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        return missing
    return format(float(v), spec) if math.isfinite(float(v)) else missing


_f = number_text


def _p(v) -> str:
    """A p-value; one that underflows to 0 reads '< 1e-300'."""
    return "&lt; 1e-300" if v == 0 else _f(v, ".2g")


def _pct(v, spec: str = ".1f", missing: str = "n/a") -> str:
    s = _f(None if v is None else 100.0 * float(v), spec, missing)
    return s if s == missing else f"{s} %"


def _table(head: list[str], rows: list[list[str]], text_cols: tuple[int, ...] = ()) -> str:
    """``rows`` hold HTML already escaped (numbers from _f)."""
    h = "".join(f"<th>{_esc(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td class='text'>{c}</td>" if j in text_cols else f"<td>{c}</td>"
                                    for j, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def missing_channels(run: PreparedRun) -> list[str]:
    """The load's channels docs/model.md names that this run does not record (no data: not compared)."""
    from .replay import OUTPUT_OF, output_channels
    expected = output_channels(dict.fromkeys(OUTPUT_OF), False)
    return [display_name(q) for q in expected if q not in run.channels]


def _input_text(run: PreparedRun, u_name: str | None) -> str:
    """What drives the replay: on a flight the aircraft's recorded motion (and the forward hook's position),
    in a tunnel the hook position or command."""
    hook = _esc(display_name(u_name)) if u_name else None
    if is_flight(run.channels):
        return "input: the aircraft's recorded motion (its ac_ columns) moves the hooks" + (
            f"; forward hook {hook}" if hook else "")
    return f"input: {hook}" if hook else "input: none recorded (no hook position or command)"


def _run_section(report: Mapping[str, Any], run: PreparedRun, att: Attribution, u_name: str | None) -> str:
    decl = report["declared"]
    missing = missing_channels(run)
    items = [f"source: {_esc(run.source.name)}; {_f(report['duration_s'], '.1f')} s, {run.t_s.size} samples "
             f"every {_f(run.dt_s, '.3g')} s",
             f"declared: load {_esc(decl['load'])}, cable model {_esc(', '.join(map(str, decl['cable_model'])))}, "
             f"aero model {_esc(decl['aero_model'])}",
             _input_text(run, u_name),
             f"channels compared ({len(report['channels'])}): {_esc(', '.join(report['channels']))}",
             "channels with no data (not recorded, not compared): " + (_esc(", ".join(missing)) if missing else "none")]
    for key, res in (("declared", att.baseline), ("augmented", att.final)):
        if res.diverged_at_s is not None:
            items.append(f"the {key} model's replay diverged at t = {_f(res.diverged_at_s, '.2f')} s: its "
                         f"channels are blank after that")
    items += [f"note: {_esc(n)}" for n in report["notes"]]
    return "<h2>Run</h2><ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _error_section(report: Mapping[str, Any]) -> str:
    rows = []
    freq = report.get("frequency", {})
    for k, b in report["baseline"].items():
        a = report["final"][k]
        off = next((n for n in b if n.startswith("trim_offset_")), None)
        unit = off.rpartition("_")[2] if off else ""
        fb, fa = freq.get("baseline", {}).get(k, {}), freq.get("final", {}).get(k, {})
        rows.append([_esc(k), _f(b["nrms"]), _f(a["nrms"]), _f(b["theil"]), _f(a["theil"]),
                     f"{_f(b.get(off))} {unit}" if off else "n/a", f"{_f(a.get(off))} {unit}" if off else "n/a",
                     _f(fb.get("cifer_j"), ".0f"), _f(fa.get("cifer_j"), ".0f")])
    return ("<h2>Error per channel, before (declared model) and after (augmented model)</h2>"
            + _table(["channel", "NRMS before", "NRMS after", "Theil before", "Theil after", "trim offset before",
                      "trim offset after", "CIFER J before", "CIFER J after"], rows)
            + "<p class='note'>NRMS: rms residual / standard deviation of the measured channel (or its "
              "instrument resolution, where it moves less); Theil's U: 0 perfect, "
              "1 no skill; CIFER J over the frequencies with coherence >= 0.6 (n/a: no hook input or no coherent "
              "point).</p>")


def _effects_section(report: Mapping[str, Any]) -> tuple[str, list[tuple[str, float, float, float, str]]]:
    rows, bars = [], []
    for e in report["effects_added"]:
        imp = e["improvement"]
        for p, d in e["parameters"].items():
            lo, hi = d["ci95"]
            rows.append([f"<b>{_esc(e['name'])}</b>", _esc(e["description"]), _esc(p), _f(d["value"], ".5g"),
                         _f(d["std"], ".2g"), f"[{_f(lo, '.5g')}, {_f(hi, '.5g')}]", _p(imp["p_value"]),
                         _f(imp["aic"], ".1f"), _pct(imp["weighted_cost_reduction"])])
            if all(math.isfinite(float(x)) for x in (d["value"], lo, hi)):
                bars.append((f"{e['name']}\n{p}", float(d["value"]), float(lo), float(hi), p))
    out = "<h2>Effects added, with their intervals</h2>"
    if rows:
        out += _table(["effect", "description", "parameter", "value", "1-sigma", "95 % interval", "p", "AIC",
                       "weighted cost cut"], rows, (1,))
        out += ("<p class='note'>The interval is from the sandwich covariance of the output-error fit with the "
                "long-run (colour and cross-channel) covariance of the residuals measured on this run.</p>")
        out += "".join(f"<p class='note'>{_esc(e['name'])}: {_esc(e['uncertainty_note'])}</p>"
                       for e in report["effects_added"])
    else:
        out += "<p>none: no library effect passed the tests</p>"
    if report.get("effects_removed"):
        out += "<p>Accepted, then dropped by the backward check: " + _esc(", ".join(
            str(r.get("name", r)) if isinstance(r, Mapping) else str(r) for r in report["effects_removed"])) + "</p>"
    return out, bars


def _proposal_section(report: Mapping[str, Any], figures_html: str = "") -> str:
    rows = []
    for d in report.get("proposed_terms", []):
        c = d["coefficient"]
        lo, hi = c["ci95"]
        imp = "; ".join(f"{_esc(k)} {_f(v.get('nrms_before'))} -> {_f(v.get('nrms_after'))}"
                        for k, v in d.get("improvement", {}).items())
        rows.append([f"<b>{_esc(d['axis'])} = k {_esc(d['regressor'])}</b>", _f(c["value"], ".4g"), _f(c["std"], ".2g"),
                     f"[{_f(lo, '.4g')}, {_f(hi, '.4g')}]", _esc(c["unit"].split(" ")[0]),
                     _f(d.get("frequency_rad_s"), ".3f", "-"), _p(d.get("p_value")),
                     _pct(d["weighted_cost_reduction"], ".0f"), imp or "n/a"])
    out = "<h2>Proposed terms outside the library</h2>"
    if rows:
        out += ("<p><i>Proposals, not added to the model</i>: a force or moment on the load (load body axes) "
                "fitted to the residual the library leaves; NRMS of the affected channels before -> after the "
                "term.</p>" + _table(["term", "k", "1-sigma", "95 % interval", "unit", "omega rad/s", "p",
                                      "weighted cost cut", "NRMS before -> after"], rows, (8,))
                + figures_html)
    else:
        out += "<p>none</p>"
    gaps = report.get("library_gaps", [])
    out += "<h2>Signs that the library does not hold the effect</h2>"
    out += ("<ul>" + "".join(f"<li>{_esc(g)}</li>" for g in gaps) + "</ul>") if gaps else "<p>none</p>"
    return out


PROPOSAL_CHANNELS_MAX = 6    # choice: a proposed term's figure shows at most this many channels,
PROPOSAL_CHANNEL_CUT = 0.2   # those whose rms error the term cuts by at least this fraction (else the best one)


def _proposal_rows(run: PreparedRun, traj: Mapping[str, Any]) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """The channels a proposed term affects, largest cut of the rms error first: (quantity, measured, model
    without the term, model with it)."""
    cuts = []
    for j, q in enumerate(traj["channels"]):
        y = run.channels[q]
        e0, e1 = (float(np.sqrt(np.mean((y - traj[k][:, j]) ** 2))) for k in ("without", "with"))
        cuts.append((1.0 - e1 / e0 if e0 > 0 else 0.0, j, q))
    cuts.sort(reverse=True)
    shown = [c for c in cuts if c[0] >= PROPOSAL_CHANNEL_CUT][:PROPOSAL_CHANNELS_MAX] or cuts[:1]
    return [(q, run.channels[q], traj["without"][:, j], traj["with"][:, j]) for _, j, q in shown]


def _proposal_figures(report: Mapping[str, Any], run: PreparedRun, att: Attribution) -> str:
    """Per proposed term, the channels it affects: measured, the model without it, the model with it (the
    forced refit's trajectory), each with the initial state eliminated as in the term's NRMS."""
    from . import figures
    out = []
    for i, (d, t) in enumerate(zip(report.get("proposed_terms", []), att.proposed)):
        traj = t.get(TRAJECTORY)
        if traj is None:
            continue
        rows = _proposal_rows(run, traj)
        term = f"{d['axis']} = {d['coefficient']['value']:.4g} {d['regressor']}"
        png = figures.proposal_figure(run.t_s, rows, f"proposed term {i + 1}: {term} (a proposal, not added to "
                                                     f"the model)")
        names = ", ".join(display_name(q) for q, *_ in rows)
        out.append(f"<div class='proposal' id='proposal-{i + 1}'>"
                   + _img(png, f"proposed term {i + 1}: measured, model without and with the term")
                   + f"<p class='note'><b>A proposal, not added to the model</b>: {_esc(term)} on the channels it "
                     f"affects most ({_esc(names)}): measured, the model without the term"
                   + (" (with the terms proposed before it)" if i else " (the augmented model)")
                   + ", and with it (its forced replay at the fitted coefficient); both with the initial state "
                     "eliminated as in the table's NRMS.</p></div>")
    return "".join(out)


CANDIDATES_SHOWN = 12   # per step in the table; the rest folded


def _candidates_section(report: Mapping[str, Any]) -> str:
    out = ("<h2>Ranked candidates</h2><p class='note'>Per step of the search, best first: AIC = 2k - T (the "
           "colour-robust statistic T relative to the step's model, lower is better), the cut of the weighted "
           "cost, p of T, and the decision.</p>")
    if not report["steps"]:
        return out + "<p>no search step was run</p>"
    for st in report["steps"]:
        rows = []
        for i, c in enumerate(st["candidates"]):
            pars = ", ".join(f"{_esc(k)} = {_f(v, '.4g')}" for k, v in c["parameters"].items())
            rows.append([str(i + 1), f"<b>{_esc(c['name'])}</b>" if c["decision"] == "added" else _esc(c["name"]),
                         pars, _f(c["aic"], ".1f"), f"{_f(c['robust_statistic'], '.1f')} ({c['dof']})",
                         _p(c["p_value"]), _pct(c["weighted_cost_reduction"]),
                         _pct(c["best_rms_reduction"]), _esc(c["decision"])])
        head = ["rank", "effect", "fitted values", "AIC", "T (dof)", "p", "weighted cost cut", "best channel rms cut",
                "decision"]
        out += f"<h3>Step {st['step']}</h3>" + _table(head, rows[:CANDIDATES_SHOWN], (1, 2, 8))
        if len(rows) > CANDIDATES_SHOWN:
            out += (f"<details><summary>{len(rows) - CANDIDATES_SHOWN} more candidates</summary>"
                    + _table(head, rows[CANDIDATES_SHOWN:], (1, 2, 8)) + "</details>")
    return out


def _lines_section(report: Mapping[str, Any]) -> str:
    rows = []
    before = report["residual"]["baseline"]
    for k, v in report["residual"]["final"].items():
        b = before.get(k, {})
        rows.append([_esc(k), _f(b.get("dominant_omega_rad_s"), ".3g"), f"{_f(b.get('line_rms'))} {_esc(b.get('line_unit', ''))}",
                     _pct(b.get("line_share_of_channel_variance"), ".2g"),
                     _f(v["dominant_omega_rad_s"], ".3g"), _p(v["line_p_value"]),
                     f"{_f(v['line_rms'])} {_esc(v['line_unit'])}", _pct(v["line_share_of_channel_variance"], ".2g"),
                     _pct(v["line_share_of_residual_variance"], ".2g"), "<b>yes</b>" if v["periodic"] else "no"])
    return ("<h2>Residual lines, sized</h2><p class='note'>Per channel, the most line-like bin of the residual's "
            "periodogram; its size is the rms of the sinusoid fitted there, and its share of the measured "
            "channel's and of the residual's variance. 'periodic': significant at the false-alarm probability "
            "shared over every bin tested and at least the channel's instrument resolution (n/a: the record is "
            "too short to test a line).</p>"
            + _table(["channel", "before: omega rad/s", "before: rms", "before: share of channel", "after: omega rad/s",
                      "after: p", "after: rms", "after: share of channel", "after: share of residual", "periodic after"],
                     rows))


def _lco_section(report: Mapping[str, Any]) -> str:
    lco = report.get("lco")
    if not lco:
        return ""
    rows = []
    for key, label in (("measured", "measured"), ("baseline", "declared model"), ("final", "augmented model")):
        d = lco.get(key, {})
        amp = d.get("amplitude_deg", {})
        rows.append([label] + [_f(amp.get(k), ".3g") for k in ("phi_deg", "theta_deg", "psi_deg")]
                    + [_f(d.get("frequency_rad_s"), ".3g"), _f(d.get("roll_yaw_phase_deg"), ".0f")])
    return (f"<h2>Limit cycle over the last {_f(lco['window_s'], '.0f')} s</h2>"
            + _table(["", "phi amplitude deg", "theta amplitude deg", "psi amplitude deg", "frequency rad/s",
                      "roll-yaw phase deg"], rows)
            + f"<p class='note'>input constant over the window: {'yes' if lco.get('input_free') else 'no'}</p>")


def html_report(report: Mapping[str, Any], run: PreparedRun, att: Attribution) -> str:
    """The report as one HTML document: the verdict first, then the run, the errors, the effects with their
    intervals, proposals and gaps, the ranked candidates, the residual lines, per-channel figures and the
    frequency responses (figures: conex_jsb.validation.figures)."""
    from . import figures
    channels = list(att.final.channels)
    band = float(run.cfg.section("validation")["spectrum_band_max_rad_s"])
    t = run.t_s
    u_name = _input_name(run)
    effects, bars = _effects_section(report)
    if bars:
        effects += _img(figures.interval_figure(bars), "fitted effects with their 95 % intervals")
    parts = [f"<p class='verdict' id='verdict'><b>Verdict:</b> {_esc(report['verdict'])}.</p>",
             _run_section(report, run, att, u_name), _error_section(report), effects,
             _proposal_section(report, _proposal_figures(report, run, att)),
             _candidates_section(report), _lines_section(report), _lco_section(report)]
    # per channel: measured against before / after, the residual, its spectrum
    parts.append("<h2>Channels: measured against the model before and after</h2>")
    missing = missing_channels(run)
    if missing:
        parts.append(f"<p>No data (not recorded): {_esc(', '.join(missing))}.</p>")
    if not report["effects_added"]:
        parts.append("<p class='note'>No library effect was added: the augmented model is the declared one (after "
                     "= before below)" + ("; the proposed terms' effect on the error is in their table" if
                                          report.get("proposed_terms") else "") + ".</p>")
    resid_after = report["residual"]["final"]
    for q in channels:
        k = display_name(q)
        line = resid_after.get(k, {})
        omega = line.get("dominant_omega_rad_s") if line.get("periodic") else None
        png = figures.channel_figure(t, q, run.channels[q], att.baseline.channels[q], att.final.channels[q], band,
                                     {"before": report["baseline"][k], "after": report["final"][k]}, omega)
        parts.append(f"<div class='channel' id='channel-{_esc(k)}'>{_img(png, f'{k}: measured, model before and after, residual')}</div>")
    # frequency responses, or spectra when the run has no input
    curves = att.frequency_curves
    if u_name is not None and curves is None:
        cache: dict = {}
        curves = {key: frequency_errors(t, run.channels[u_name], run.channels, res.channels, channels, cache)
                  for key, res in (("baseline", att.baseline), ("final", att.final))}
    if u_name is not None and curves and curves.get("final"):
        parts.append(f"<h2>Frequency responses to {_esc(display_name(u_name))}: measured against the model</h2>"
                     "<p class='note'>Measured: H1 = G_uy / G_uu with coherence g^2 (composite Welch windows), solid "
                     "where g^2 >= 0.6, grey elsewhere; the model's response is the same estimate from its replay "
                     "driven by the same input, before (dashed) and after; J: CIFER's cost against the measured "
                     "response.</p><div class='grid'>")
        for k, after in curves["final"].items():
            q = next(c for c in channels if display_name(c) == k)
            parts.append(f"<div class='frf' id='frf-{_esc(k)}'>"
                         + _img(figures.frequency_figure(q, u_name, curves["baseline"][k], after), f"{k} frequency response")
                         + "</div>")
        parts.append("</div>")
    else:
        why = ("the run has no input (no hook position or command column)" if u_name is None
               else f"the input {display_name(u_name)} has no excited frequency band")
        parts.append(f"<h2>Spectra: measured against the model</h2><p>No frequency response: {_esc(why)}. The "
                     "spectra of the measured channels and of the model's replays before and after are shown "
                     "instead.</p><div class='grid'>")
        for q in channels:
            png = figures.spectra_figure(t, q, run.channels[q], att.baseline.channels[q], att.final.channels[q], band)
            parts.append(f"<div class='frf' id='spectrum-{_esc(display_name(q))}'>{_img(png, f'{display_name(q)} spectra')}</div>")
        parts.append("</div>")
    return page(f"conex-jsb validation: {run.source.name}",
                f"<h1>Validation of {_esc(run.source.name)}</h1>" + "".join(parts))


def write_html(report: Mapping[str, Any], run: PreparedRun, att: Attribution, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html_report(report, run, att), encoding="utf-8")
    return path
