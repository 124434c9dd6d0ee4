"""What a clearance writes beside its runs (``OUT/results.parquet``, every run):

- ``clearance.json``: the spec's decision rule, criteria and uncertain inputs with their provenance, each point
  (probabilities and intervals per criterion, runs, decision), each (axis value, mode)'s cleared airspeed with
  its band, binding criterion and sensitivity ranking, the rounds, every run that did not finish;
- ``clearance.md``: the report, opening with the sentence the clearance engineer signs;
- ``clearance.html``: the same report as one self-contained page (the figure embedded), to mail or archive;
- ``clearance.png``: the exceedance probability against airspeed with its interval, one colour per control
  mode, the cleared airspeeds marked; with a second axis, beside it the cleared airspeed against that axis with
  its band;
- ``samples.parquet``: each sample's uncertain values (sample ``j`` is case ``point * samples + j``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..htmlpage import markdown_html, page, png_src
from ..outfile import json_safe
from ..runfile import atomic_write
from .envelope import Envelope
from .run import ClearanceSummary
from .spec import DIMENSIONLESS, RUN_FAILED, Clearance

MODE_PHRASE = {"open-loop": "open loop", "ach": "with the ACH",
               "ach+cable-length": "with the ACH and the rear cable-length control"}
MODE_COLOUR = {"open-loop": "tab:red", "ach": "tab:blue", "ach+cable-length": "tab:green"}


def _kt(v: float) -> str:
    return f"{v:g} kt"


def cleared_by_mode(cl: Clearance, env: Envelope) -> dict[str, float]:
    """Each mode's cleared airspeed over every value of the second axis (the lowest of them); NaN: none."""
    out = {}
    for m in cl.control:
        vals = [b["cleared_kt"] for b in env.boundary if b["run.control"] == m]
        out[m] = math.nan if any(math.isnan(v) for v in vals) else min(vals)
    return out


def sentence(cl: Clearance, env: Envelope) -> str:
    """'This container, on this sling, may be flown to N kt open loop and M kt with the ACH, at 95 % confidence.'
    With a second axis: the lowest cleared airspeed over its values; a mode cleared at none of the tested
    airspeeds (at some axis value) is said so, naming those values."""
    conf = f"{100 * cl.confidence:g} %"
    parts, never = [], []
    for m, v in cleared_by_mode(cl, env).items():
        if math.isnan(v):
            never.append(m)
        else:
            parts.append(f"{_kt(v)} {MODE_PHRASE[m]}")
    axis = f" at every {cl.axis_key} from {min(cl.axis_values):g} to {max(cl.axis_values):g}" if cl.axis_key else ""
    text = "This container, on this sling,"
    if parts:
        text += " may be flown to " + (", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0])
        text += axis + f", at {conf} confidence."
    for m in never:
        where = ""
        if cl.axis_key:
            at = [b[cl.axis_key] for b in env.boundary if b["run.control"] == m and math.isnan(b["cleared_kt"])]
            where = f" at {cl.axis_key} {', '.join(f'{a:g}' for a in at)}"
        text += ((" It" if text.endswith(".") else "") + f" may not be flown {MODE_PHRASE[m]} at any tested "
                 f"airspeed (the slowest tested: {_kt(cl.airspeeds_kt[0])}){where}, at {conf} confidence.")
    return text


def _rule(cl: Clearance) -> str:
    method = {"clopper-pearson": "Clopper-Pearson", "wilson": "Wilson"}[cl.interval]
    if cl.deterministic:
        return ("No input is uncertain: one run per airspeed decides it; an airspeed is cleared when no criterion "
                "is exceeded there and at every slower tested airspeed.")
    return (f"An airspeed is cleared when the probability of exceeding any criterion there is below "
            f"{100 * cl.p_max:g} % at {100 * cl.confidence:g} % confidence (the upper end of its two-sided "
            f"{method} interval over the runs at that airspeed), and so is every slower tested airspeed. Runs that "
            f"did not finish (diverged, tumbled, no equilibrium, error) count as exceedances.")


def clearance_doc(cl: Clearance, summary: ClearanceSummary) -> dict:
    env = summary.envelope
    return {
        "sentence": sentence(cl, env),
        "name": cl.name, "description": cl.description, "mode": cl.mode, "load": cl.load,
        "fingerprint": cl.fingerprint(), "study_fingerprint": cl.study.fingerprint(),
        "confidence": cl.confidence, "exceedance_probability_max": cl.p_max, "interval": cl.interval,
        "sampling": cl.sampling, "seed": cl.seed, "samples_min": cl.samples_min, "samples_max": cl.samples_max,
        "airspeeds_kt": cl.airspeeds_kt, "control": cl.control,
        "axis": {"key": cl.axis_key, "values": cl.axis_values} if cl.axis_key else None,
        "criteria": [{"name": c.name, "exceeded_when": "above" if c.sense == "max" else "below",
                      "limit": c.limit_given, "unit": c.unit, "limit_in_metric_unit": c.limit,
                      "provenance": c.provenance} for c in cl.criteria],
        "uncertain": [{"key": q.key, "source": q.source, "distribution": q.dist, "provenance": q.provenance}
                      for q in cl.uncertain],
        "report": cl.report or None,
        "cleared_kt": cleared_by_mode(cl, env),
        "boundary": env.boundary,
        "points": env.points.to_dict(orient="records"),
        "rounds": summary.rounds,
        "runs": env.n_runs, "run_now": summary.n_run, "resumed": summary.n_resumed,
        "elapsed_s": summary.elapsed_s, "runs_per_s": summary.rate_runs_s(), "where": summary.where,
        "failed_runs": env.failures,
    }


def _pct(p: float) -> str:
    return f"{100 * p:.1f} %"


def markdown(cl: Clearance, doc: dict) -> str:
    env_pts = pd.DataFrame(doc["points"])
    lines = [doc["sentence"], "", f"# Clearance: {cl.name}", ""]
    if cl.description:
        lines += [cl.description, ""]
    lines += [_rule(cl), "",
              f"Load `{cl.load}`, {cl.mode} runs, control modes {', '.join(cl.control)}; airspeeds "
              f"{', '.join(f'{v:g}' for v in cl.airspeeds_kt)} kt; {doc['runs']} runs in {len(doc['rounds'])} "
              f"round(s) ({doc['run_now']} flown by the last invocation, {doc['resumed']} found done).", "",
              "## Criteria", "", "| criterion | exceeded when | limit | provenance |", "| --- | --- | --- | --- |"]
    for c in doc["criteria"]:
        unit = "(a fraction)" if c["unit"] == DIMENSIONLESS else c["unit"]
        lines.append(f"| {c['name']} | {c['exceeded_when']} | {c['limit']:g} {unit} | {c['provenance']} |")
    lines.append(f"| {RUN_FAILED} | the run did not finish | - | every such run exceeds every criterion |")
    lines += ["", "## Uncertain inputs", ""]
    if cl.uncertain:
        lines += ["| input | distribution | provenance |", "| --- | --- | --- |"]
        for q in doc["uncertain"]:
            d = ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in q["distribution"].items())
            lines.append(f"| {q['key']} | {d} | {q['provenance']} |")
        if cl.report and cl.report.get("correlation") is not None:
            lines += ["", "The report's effects are drawn jointly normal with the report's correlation "
                      f"{np.round(np.array(cl.report['correlation']), 3).tolist()}."]
        if cl.report and cl.report.get("not_carried"):
            lines += ["", "Not carried (they change what was recorded, not the load): "
                      + ", ".join(e["name"] for e in cl.report["not_carried"]) + "."]
        lines += ["", f"{cl.sampling} samples (scipy.stats.qmc, seed {cl.seed}), the same at every airspeed, "
                  f"{cl.samples_min} to {cl.samples_max} per airspeed."]
    else:
        lines.append("None: the runs are deterministic.")
    lines += ["", "## Cleared airspeed", "",
              "| " + (f"{cl.axis_key} | " if cl.axis_key else "") + "control | cleared | band | binding criterion "
              "| at | its probability | binding input | runs |",
              "| " + ("--- | " if cl.axis_key else "") + "--- | --- | --- | --- | --- | --- | --- | --- |"]
    for b in doc["boundary"]:
        c = b["binding"]
        band = f"{_num(b['band_kt'][0])} - {_num(b['band_kt'][1])}"
        lines.append("| " + (f"{b[cl.axis_key]:g} | " if cl.axis_key else "") + f"{b['run.control']} | "
                     f"{_num(b['cleared_kt'])} | {band} | {c['criterion']}{' (beyond the tested speeds)' if c['beyond_tested'] else ''} "
                     f"| {c['at_kt']:g} kt | {_pct(c['p'])} [{_pct(c['low'])}, {_pct(c['high'])}] | "
                     f"{c['input'] or '-'} | {b['runs']} |")
    if not cl.deterministic:
        lines += ["", "## What moves the cleared airspeed", "",
                  "Spearman correlation of each sample's own cleared airspeed with the input, and the difference "
                  "of the mean cleared airspeed between the input's upper and lower thirds.", ""]
        for b in doc["boundary"]:
            head = (f"{cl.axis_key} {b[cl.axis_key]:g}, " if cl.axis_key else "") + b["run.control"]
            ranked = "; ".join(f"{s['input']} (rho {s['spearman']:+.2f}, {s['moves_cleared_kt']:+.1f} kt)"
                               for s in b["sensitivity"]) or "not enough samples at every airspeed"
            lines.append(f"- {head}: {ranked}")
    lines += ["", "## Per airspeed", "", "![clearance](clearance.png)", "",
              "| " + (f"{cl.axis_key} | " if cl.axis_key else "") + "control | airspeed | runs | P(exceed) | "
              f"{100 * cl.confidence:g} % interval | decision |",
              "| " + ("--- | " if cl.axis_key else "") + "--- | --- | --- | --- | --- | --- |"]
    for _, p in env_pts.iterrows():
        lines.append("| " + (f"{p[cl.axis_key]:g} | " if cl.axis_key else "") + f"{p['run.control']} | "
                     f"{p['run.airspeed_kt']:g} kt | {p['n']} | {_pct(p['p'])} | [{_pct(p['low'])}, "
                     f"{_pct(p['high'])}] | {p['decision']} |")
    lines += ["", "## Runs that did not finish", ""]
    if doc["failed_runs"]:
        lines += ["| case | status | control | airspeed | error |", "| --- | --- | --- | --- | --- |"]
        for f in doc["failed_runs"]:
            lines.append(f"| {f['case_id']} | {f['status']} | {f['run.control']} | {f['run.airspeed_kt']:g} kt | "
                         f"{str(f['error'])[:160].replace('|', '/')} |")
    else:
        lines.append("None.")
    lines += ["", "Every run: `results.parquet`; the samples: `samples.parquet`; the numbers: `clearance.json`.", ""]
    return "\n".join(lines)


def _num(v: float) -> str:
    return "none" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:g} kt"


def figure(cl: Clearance, env: Envelope, path: Path) -> Path:
    from ..analysis.plots import pyplot, save_figure
    plt = pyplot()
    n_panels = 2 if cl.axis_key else 1
    fig, axes = plt.subplots(1, n_panels, figsize=(6.8 * n_panels, 4.6), squeeze=False)
    ax = axes[0][0]
    pts = env.points
    styles = ["-", "--", ":", "-."]
    axis_vals = list(dict.fromkeys(pts[cl.axis_key])) if cl.axis_key else [None]
    for k, m in enumerate(cl.control):      # k: a cleared line drawn a hair right of the previous mode's
        for i, a in enumerate(axis_vals):
            g = pts[(pts["run.control"] == m) & ((pts[cl.axis_key] == a) if cl.axis_key else True)]
            g = g.sort_values("run.airspeed_kt")
            label = MODE_PHRASE[m] + (f", {cl.axis_key} {a:g}" if cl.axis_key else "")
            ax.plot(g["run.airspeed_kt"], g["p"], styles[i % 4], marker="o", color=MODE_COLOUR[m], label=label)
            ax.fill_between(g["run.airspeed_kt"], g["low"], g["high"], color=MODE_COLOUR[m], alpha=0.15)
        v = cleared_by_mode(cl, env)[m]
        if not math.isnan(v):
            ax.axvline(v + 0.004 * k * np.ptp(cl.airspeeds_kt), color=MODE_COLOUR[m], lw=1.0, ls="--",
                       label=f"{MODE_PHRASE[m]}: cleared to {v:g} kt")
    ax.axhline(cl.p_max, color="k", lw=0.8, ls=":", label=f"accepted {100 * cl.p_max:g} %")
    ax.set_xlabel("airspeed [kt]")
    ax.set_ylabel("probability of exceeding any criterion")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{cl.name}\nexceedance probability, {100 * cl.confidence:g} % interval", fontsize=10)
    if cl.axis_key:
        ax2 = axes[0][1]
        for m in cl.control:
            bs = sorted((b for b in env.boundary if b["run.control"] == m), key=lambda b: b[cl.axis_key])
            x = [b[cl.axis_key] for b in bs]
            lo = [b["band_kt"][0] for b in bs]
            hi = [b["band_kt"][1] for b in bs]
            ax2.plot(x, [b["cleared_kt"] for b in bs], "o-", color=MODE_COLOUR[m], label=MODE_PHRASE[m])
            ax2.plot(x, hi, "--", color=MODE_COLOUR[m], lw=0.8)
            ax2.fill_between(x, np.nan_to_num(lo, nan=0.0), np.nan_to_num(hi, nan=0.0), color=MODE_COLOUR[m],
                             alpha=0.15)
        ax2.set_xlabel(cl.axis_key)
        ax2.set_ylabel("cleared airspeed [kt]")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8)
        ax2.set_title("cleared boundary (band: not yet refused)")
    return save_figure(fig, path)


def html(cl: Clearance, md: str, png: bytes) -> str:
    """The Markdown report as one page: its first paragraph, the sentence to sign, set apart; the figure
    embedded in place of its file link."""
    body = markdown_html(md).replace('src="clearance.png"', f'src="{png_src(png)}"')
    body = body.replace("<p>", "<p class='verdict'>", 1)
    return page(f"conex-jsb clearance: {cl.name}", body)


def write_outputs(cl: Clearance, summary: ClearanceSummary) -> list[Path]:
    out = summary.out_dir
    doc = clearance_doc(cl, summary)
    md = markdown(cl, doc)
    files = [out / "clearance.json", out / "clearance.md", out / "samples.parquet"]
    atomic_write(files[0], json.dumps(json_safe(doc), indent=2, allow_nan=False))
    atomic_write(files[1], md)
    samples = pd.DataFrame({"sample": np.arange(cl.samples.shape[0]),
                            **{q.key: list(cl.samples[:, i]) for i, q in enumerate(cl.uncertain)}})
    atomic_write(files[2], lambda tmp: samples.to_parquet(tmp, index=False))
    png = figure(cl, summary.envelope, out / "clearance.png")
    files.append(png)
    files.append(out / "clearance.html")
    atomic_write(files[-1], html(cl, md, png.read_bytes()))
    summary.files = [out / "results.parquet", *files]
    return summary.files
