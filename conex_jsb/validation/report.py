"""The validation report: error before and after, the effects added with uncertainty, the verdict.

:func:`validate` is the library entry point (reads one run, attributes, returns the report dict);
:func:`write_json` / :func:`write_html` put it on disk. The HTML shows time overlays, frequency-response
overlays and the residual spectrum, before and after.
"""

from __future__ import annotations

import base64
import io
import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..outfile import json_safe
from ..units import from_internal
from ..runfile import QUANTITIES
from .attribution import Attribution, Settings, attribute
from .measured import PreparedRun, prepare
from .residuals import (channel_errors, correlations, display_name, dominant_line, frequency_errors, periodogram,
                        spectrum)

NO_EFFECT = "no significant missing effect"


def _residual_summary(run: PreparedRun, pred: Mapping[str, np.ndarray], channels, band: float, alpha: float) -> dict:
    """Per channel: the residual's most line-like periodogram bin, its p-value, and whether it is periodic at
    the false-alarm probability ``alpha`` shared (Bonferroni) over every bin tested on every channel."""
    out, lines = {}, {}
    signals = {k: v for k, v in run.channels.items()}
    for q in channels:
        e = run.channels[q] - pred[q]
        om, psd, lobe = periodogram(run.t_s, e, band)
        lines[q] = dominant_line(om, psd, lobe)
    tests = max(sum(v["tests"] for v in lines.values()), 1)
    for q in channels:
        e = run.channels[q] - pred[q]
        line = lines[q]
        corr = correlations(e, {k: v for k, v in signals.items() if k != q})
        top = sorted(corr.items(), key=lambda kv: -abs(kv[1]))[:3]
        size = line_size(run.t_s, e, run.channels[q], line["omega_rad_s"])
        unit = QUANTITIES[q][1]
        out[display_name(q)] = {"dominant_omega_rad_s": line["omega_rad_s"], "peak_to_median": line["peak_to_median"],
                                "line_p_value": line["p_value"],
                                "line_rms": float(from_internal(size["rms"], unit)), "line_unit": unit,
                                "line_share_of_residual_variance": size["share_residual"],
                                "line_share_of_channel_variance": size["share_channel"],
                                "periodic": bool(line["p_value"] < alpha / tests),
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


def _line_phrase(resid: Mapping[str, dict], periodic: list[str]) -> str:
    """'largest: psi_deg 0.1 deg rms, 0.03 % of the channel's variance, 40 % of its residual's'."""
    k = max(periodic, key=lambda c: resid[c]["line_share_of_channel_variance"]
            if math.isfinite(resid[c]["line_share_of_channel_variance"]) else -1.0)
    d = resid[k]
    return (f" (largest: {k} {d['line_rms']:.3g} {d['line_unit']} rms, {100 * d['line_share_of_channel_variance']:.2g} % "
            f"of the channel's variance, {100 * d['line_share_of_residual_variance']:.2g} % of its residual's)")


def _hook_signal(run: PreparedRun):
    for q in ("y_hook_fwd", "y_cmd"):
        if q in run.channels:
            return run.channels[q]
    return None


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


def build_report(run: PreparedRun, att: Attribution) -> dict[str, Any]:
    s = run.cfg.section("validation")
    band, alpha = float(s["spectrum_band_max_rad_s"]), float(s["false_alarm_probability"])
    channels = list(att.final.channels)
    u = _hook_signal(run)
    base_err = channel_errors(run.channels, att.baseline.channels, channels)
    final_err = channel_errors(run.channels, att.final.channels, channels)
    added = []
    accepted = {st.accepted.name: st.accepted for st in att.steps if st.accepted is not None}
    for a, unc in zip(att.applied, att.uncertainty):
        f = accepted[a.name]
        added.append({"name": f.name, "description": f.effect.description, "place": f.effect.place,
                      "parameters": {unc["parameter"]: {"value": unc["value"], "std": unc["std"], "ci95": unc["ci95"]}},
                      "improvement": {"robust_statistic": f.lr, "dof": f.dof, "p_value": f.p_value, "aic": f.aic,
                                      "weighted_cost_reduction": f.cost_reduction,
                                      "rms_reduction": {display_name(q): r for q, r in f.rms_reduction.items()}},
                      "uncertainty_note": (f"1-sigma from the sandwich covariance of the output-error fit, with the "
                                           f"long-run (colour and cross-channel) covariance of the residuals "
                                           f"measured on this run; {unc['colour_inflation']:.1f}x the white-noise "
                                           f"estimate ({unc['white_noise_std']:.2g})"),
                      "correlation": unc["correlation"]})
    # a parameter's final value after the joint refit
    for entry, a in zip(added, att.applied):
        entry["parameters"][a.effect.parameters[0].name]["value"] = float(a.values[0])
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
    if not added and not periodic:
        verdict = NO_EFFECT
    elif not added:
        w = np.median([resid_after[k]["dominant_omega_rad_s"] for k in periodic])
        verdict = (f"{NO_EFFECT} from the library; an unexplained periodic residual remains near {w:.2f} rad/s "
                   f"in {', '.join(periodic)}" + _line_phrase(resid_after, periodic))
    else:
        parts = []
        for e in added:
            pars = ", ".join(f"{k} = {d['value']:.4g} +- {d['std']:.2g}" for k, d in e["parameters"].items())
            parts.append(f"{e['name']} ({pars})")
        names = ", ".join(parts)
        verdict = f"missing effect(s) found: {names}"
        if periodic:
            w = np.median([resid_after[k]["dominant_omega_rad_s"] for k in periodic])
            verdict += f"; an unexplained periodic residual remains near {w:.2f} rad/s in {', '.join(periodic)}" + _line_phrase(resid_after, periodic)
    proposed = []
    for t in att.proposed:
        d = dict(t)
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
    if att.proposal_note:
        verdict += "; " + att.proposal_note
    return {
        "run": str(run.source), "duration_s": run.duration_s, "notes": run.notes,
        "declared": {"load": run.cfg.load_name, "cable_model": list(run.cfg.cable.model), "aero_model": run.cfg.aero.model},
        "channels": [display_name(q) for q in channels],
        "baseline": base_err, "effects_added": added, "effects_removed": att.removed, "final": final_err,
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


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def write_html(report: Mapping[str, Any], run: PreparedRun, att: Attribution, path: str | Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    channels = list(att.final.channels)
    band = float(run.cfg.section("validation")["spectrum_band_max_rad_s"])
    imgs = []
    t = run.t_s
    fig, axes = plt.subplots(len(channels), 1, figsize=(10, 1.8 * len(channels)), sharex=True, squeeze=False)
    for ax, q in zip(axes[:, 0], channels):
        unit = QUANTITIES[q][1]
        ax.plot(t, from_internal(run.channels[q], unit), "k", lw=0.8, label="measured")
        ax.plot(t, from_internal(att.baseline.channels[q], unit), "r--", lw=0.8, label="declared model")
        ax.plot(t, from_internal(att.final.channels[q], unit), "b", lw=0.8, label="augmented model")
        ax.set_ylabel(display_name(q))
    axes[0, 0].legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    imgs.append(("Time histories", _png(fig)))
    plt.close(fig)
    fig, axes = plt.subplots(len(channels), 1, figsize=(10, 1.8 * len(channels)), sharex=True, squeeze=False)
    for ax, q in zip(axes[:, 0], channels):
        for pred, style, lab in ((att.baseline.channels, "r", "before"), (att.final.channels, "b", "after")):
            om, psd = spectrum(t, run.channels[q] - pred[q], band)
            ax.semilogy(om, psd, style, lw=0.8, label=lab)
        ax.set_ylabel(display_name(q))
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("omega [rad/s]")
    imgs.append(("Residual spectrum, before and after", _png(fig)))
    plt.close(fig)
    u = _hook_signal(run)
    if u is not None:
        curves = att.frequency_curves
        if curves is None:
            cache: dict = {}
            curves = {k: frequency_errors(t, u, run.channels, pred.channels, channels, cache)
                      for k, pred in (("baseline", att.baseline), ("final", att.final))}
        before, after = curves["baseline"], curves["final"]
        if after:
            keys = list(after)[:6]
            fig, axes = plt.subplots(3, len(keys), figsize=(3.2 * len(keys), 6), squeeze=False)
            for j, k in enumerate(keys):
                om = np.asarray(after[k]["omega_rad_s"])
                f = lambda a: np.array([np.nan if v is None else v for v in a])
                for r, key in enumerate(("magnitude_db", "phase_deg")):
                    axes[r, j].semilogx(om, f(after[k]["measured"][key]), "k", label="measured")
                    axes[r, j].semilogx(om, f(before[k]["replay"][key]), "r--", label="before")
                    axes[r, j].semilogx(om, f(after[k]["replay"][key]), "b", label="after")
                axes[2, j].semilogx(om, f(after[k]["measured"]["coherence"]), "k")
                axes[2, j].axhline(0.6, color="g", lw=0.6)
                axes[0, j].set_title(f"{k} / hook", fontsize=8)
            axes[0, 0].legend(fontsize=6)
            imgs.append(("Frequency responses (hook input), before and after", _png(fig)))
            plt.close(fig)
    rows = "".join(f"<tr><td>{k}</td><td>{v['nrms']:.3f}</td><td>{v['theil']:.3f}</td>"
                   f"<td>{report['final'][k]['nrms']:.3f}</td><td>{report['final'][k]['theil']:.3f}</td></tr>"
                   for k, v in report["baseline"].items())
    eff = "".join(f"<li><b>{e['name']}</b>: " + ", ".join(f"{p} = {d['value']:.4g} &plusmn; {d['std']:.2g} (95 %: "
                                                        f"{d['ci95'][0]:.4g} .. {d['ci95'][1]:.4g})"
                                                        for p, d in e["parameters"].items()) + "</li>"
                  for e in report["effects_added"]) or "<li>none</li>"
    prop = "".join(f"<li><b>{d['axis']} = k {d['regressor']}</b>: k = {d['coefficient']['value']:.4g} &plusmn; "
                   f"{d['coefficient']['std']:.2g} {d['coefficient']['unit'].split(' ')[0]} (95 %: "
                   f"{d['coefficient']['ci95'][0]:.4g} .. {d['coefficient']['ci95'][1]:.4g}); cuts the weighted cost "
                   f"by {100 * d['weighted_cost_reduction']:.0f} %; <i>a proposal, not added to the model</i></li>"
                   for d in report.get("proposed_terms", [])) or "<li>none</li>"
    gaps = "".join(f"<li>{g}</li>" for g in report.get("library_gaps", [])) or "<li>none</li>"
    cand = ""
    if report["steps"]:
        cand = "".join(f"<tr><td>{c['name']}</td><td>{c['aic']:.1f}</td><td>{100 * c['weighted_cost_reduction']:.1f} %</td>"
                       f"<td>{c['p_value']:.3g}</td><td>{c['decision']}</td></tr>" for c in report["steps"][0]["candidates"][:10])
    lines = "".join(f"<tr><td>{k}</td><td>{v['dominant_omega_rad_s']:.3g}</td><td>{v['line_p_value']:.2g}</td>"
                    f"<td>{v['line_rms']:.3g} {v['line_unit']}</td><td>{100 * v['line_share_of_channel_variance']:.2g} %</td>"
                    f"<td>{100 * v['line_share_of_residual_variance']:.2g} %</td><td>{'yes' if v['periodic'] else 'no'}</td></tr>"
                    for k, v in report["residual"]["final"].items())
    html = (f"<!doctype html><html><head><meta charset='utf-8'><title>conex-jsb validation</title></head><body>"
            f"<h1>Validation of {run.source.name}</h1><p><b>Verdict:</b> {report['verdict']}</p>"
            f"<p>Notes: {'; '.join(report['notes']) or 'none'}</p><h2>Effects added</h2><ul>{eff}</ul>"
            f"<h2>Proposed terms outside the library</h2><ul>{prop}</ul>"
            f"<h2>Signs that the library does not hold the effect</h2><ul>{gaps}</ul>"
            f"<h2>Ranked candidates (first step)</h2><table border=1 cellpadding=3><tr><th>effect</th><th>AIC</th>"
            f"<th>weighted cost cut</th><th>p</th><th>decision</th></tr>{cand}</table>"
            f"<h2>Residual lines after (size)</h2><table border=1 cellpadding=3><tr><th>channel</th><th>omega rad/s</th>"
            f"<th>p</th><th>rms</th><th>share of channel variance</th><th>share of residual variance</th>"
            f"<th>periodic</th></tr>{lines}</table>"
            f"<h2>Error per channel</h2><table border=1 cellpadding=3><tr><th>channel</th><th>NRMS before</th>"
            f"<th>Theil before</th><th>NRMS after</th><th>Theil after</th></tr>{rows}</table>"
            + "".join(f"<h2>{title}</h2><img src='data:image/png;base64,{b64}'/>" for title, b64 in imgs)
            + "</body></html>")
    path.write_text(html, encoding="utf-8")
    return path
