"""``conex-jsb report``: the paper's results reproduced side by side (docs/paper-comparison.md + figures).

Only the block between the markers below is rewritten, so the other sections of the same file stay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import Config, load_config
from .freqresp import cifer_cost, frequency_response, model_response
from .heldout import PRINTED_EQ5_DT_S, held_out_checks, lco_run, lco_text, printed_eq5, sweep_run_91kt
from ..load.linearize import linearize
from .modes import find_mode, modes
from .plots import plot_eigenvectors, plot_frf, plot_locus, plot_lco, plot_trim
from .sweep import locus_table, modal_sweep, onset_airspeed_kt
from .trim import slack_airspeed_kt, trim_sweep

BEGIN = "<!-- BEGIN conex-jsb report: isolated load (generated; edit conex_jsb/analysis/report.py instead) -->"
END = "<!-- END conex-jsb report: isolated load -->"

PAPER_TABLE2 = {  # paper Table 2, 91 kt, [real, imag] rad/s (paper_results.toml)
    "lateral cable stretching": (-1.25, 19.9), "longitudinal cable stretching": (-0.677, 18.4),
    "2nd longitudinal cable stretching": (-1.49, 9.88), "roll-yaw coupled": (0.342, 4.40),
    "longitudinal pendulum": (-0.062, 2.04), "lateral pendulum": (0.003, 1.32),
}


@dataclass
class Row:
    quantity: str
    paper: str
    ours: str
    difference: str
    why: str


def _pct(ours: float, paper: float) -> str:
    return f"{100 * (ours - paper) / abs(paper):+.1f} %"


def _no_progress(step: str) -> None:
    """The default progress callback of the report's steps: says nothing."""


def compute(cfg: Config, out_dir: Path, quick: bool = False, progress=_no_progress,
            written: list[Path] | None = None) -> list[Row]:
    """The isolated-load rows (paper against ours), the figures written into ``out_dir/figures`` (their paths
    appended to ``written``); ``progress(step)`` is told each step as it starts."""
    fig_dir = out_dir / "figures"
    rows: list[Row] = []
    figures = written if written is not None else []
    progress("trim against airspeed (Fig. 6)")

    # Fig. 6: trim against airspeed, slack airspeed
    trim = trim_sweep(cfg, np.arange(0.0, 150.0 + 1e-9, 5.0))
    slack = slack_airspeed_kt(cfg)
    recs = [p.record() for p in trim]
    figures.append(plot_trim(recs, fig_dir / "fig06_trim.png", slack))
    tested = [r for r in recs if r["airspeed_kt"] <= 105.0]  # the tunnel's range
    d_theta_f = tested[-1]["theta_fwd_deg"] - tested[0]["theta_fwd_deg"]
    preset_cd_x = load_config(cfg.load_name).aero.cd_x
    if cfg.aero.cd_x == preset_cd_x:
        slack_why = (f"the load trails aft under drag; cd_x = {cfg.aero.cd_x:g} is calibrated (`conex-jsb calibrate`, "
                     "preset provenance) jointly with the other estimates to this speed and the 91 kt modes and "
                     "ACH margins, weighted by their aims: a compromise, not a fit to this row alone (see "
                     "Calibration)")
    else:
        slack_why = (f"the load trails aft under drag; cd_x = {cfg.aero.cd_x:g} from the configuration given (the "
                     f"preset's calibrated value is {preset_cd_x:g})")
    rows.append(Row("rear-cable slack airspeed (trim)", "105 kt (linear analysis), 104 kt (tunnel)",
                    f"{slack:.1f} kt" if slack else "none below 250 kt",
                    f"{slack - 105:+.1f} kt" if slack else "-", slack_why))
    rows.append(Row("theta_F change over 0-105 kt", "about 30 deg", f"{d_theta_f:.1f} deg",
                    f"{d_theta_f - 30:+.1f} deg", "follows the calibrated drag coefficient (not a calibration target)"))
    rows.append(Row("trim trend", "tau_F rises, tau_R falls; psi, phi near zero",
                    f"tau_F {recs[0]['tau_fwd_g']:.2f} -> {recs[-1]['tau_fwd_g']:.2f} g, tau_R "
                    f"{recs[0]['tau_rear_g']:.2f} -> {recs[-1]['tau_rear_g']:.2f} g, |psi|,|phi| < "
                    f"{max(max(abs(r['psi_deg']), abs(r['phi_deg'])) for r in recs):.1g} deg", "same trend", "the sling is symmetric"))

    # Fig. 15: modes against airspeed; Table 2 at 91 kt
    progress("modes against airspeed (Fig. 15, Table 2)")
    sweep = modal_sweep(cfg, np.arange(0.0, 200.0 + 1e-9, 5.0))
    figures.append(plot_locus(locus_table(sweep), fig_dir / "fig15_root_locus.png", slack))
    onset = onset_airspeed_kt(cfg, "roll-yaw coupled", sweep)
    rows.append(Row("roll-yaw mode turns unstable", "50 kt", f"{onset:.1f} kt" if onset else "never",
                    f"{onset - 50:+.1f} kt" if onset else "-",
                    "the lag of the unsteady yaw moment (paper eqs. 4-5, paper data) is the only destabilising "
                    "term (with the static moment alone the mode is damped), and ours is too small and nearly flat "
                    "in speed; what settles it: ref. [5]'s time base, or a forced yaw oscillation in the tunnel "
                    "(the yaw moment's phase against psi at 1-5 rad/s); see \"Why the paper's limit cycle is "
                    "missed\""))
    lin91 = linearize(cfg, 91.0)
    m91 = modes(lin91)
    figures.append(plot_eigenvectors([find_mode(m91, n) for n in ("lateral pendulum", "roll-yaw coupled")],
                                     fig_dir / "fig14_eigenvectors_91kt.png"))
    for name, (re_p, im_p) in PAPER_TABLE2.items():
        try:
            m = find_mode(m91, name)
        except KeyError:
            rows.append(Row(f"{name}, 91 kt", f"{re_p} +- {im_p}i", "not found", "-", "no mode of that name"))
            continue
        why = {"lateral pendulum": "pendulum geometry (paper rigging); damping from aero and cables",
               "longitudinal pendulum": "pendulum geometry; the trail angle follows the drag estimate",
               "roll-yaw coupled": "see the onset row",
               }.get(name, "cable stretching follows the slope of the estimated cable curve (paper Fig. 10 "
                           "is not reproduced in the text) at the trim tensions")
        rows.append(Row(f"{name}, 91 kt", f"{re_p} +- {im_p}i", f"{m.real_rad_s:.3f} +- {m.imag_rad_s:.2f}i",
                        f"imag {_pct(m.imag_rad_s, im_p)}, real {m.real_rad_s - re_p:+.3f}", why))

    # hover pendulum
    hover = find_mode(modes(linearize(cfg, 0.0)), "lateral pendulum")
    rows.append(Row("hover lateral pendulum", "stable, lightly damped; no LCO",
                    f"{hover.real_rad_s:.4f} +- {hover.imag_rad_s:.3f}i (zeta {hover.damping:.4f})",
                    "agrees" if hover.real_rad_s <= 0 else "unstable",
                    "no aerodynamic damping in hover; only cable damping, which the pendulum barely strains"))

    # Fig. 8: nonlinear LCO runs
    progress("tunnel LCO runs (Fig. 8)")
    speeds = [40.0, 65.0, 80.0, 100.0] if quick else [30.0, 40.0, 50.0, 65.0, 80.0, 91.0, 100.0, 105.0]
    duration, window = (100.0, 30.0) if quick else (200.0, 40.0)
    lco_rows = [lco_run(cfg, v, duration, window) for v in speeds]
    figures.append(plot_lco(lco_rows, fig_dir / "fig08_lco.png"))
    by_v = {r["airspeed_kt"]: r for r in lco_rows}
    freqs = [r["lco_frequency_rad_s"] for r in lco_rows if r["amplitude_deg"]["psi"] > 1.0]
    rows.append(Row("LCO frequency (nonlinear runs)", "2.5-4.5 rad/s",
                    f"{min(freqs):.2f}-{max(freqs):.2f} rad/s" if freqs else "no LCO", "inside" if freqs and
                    2.5 <= min(freqs) and max(freqs) <= 4.5 else "outside", "the roll-yaw mode's frequency"))
    for v, psi_p, phi_p in ((80.0, 20, 15), (100.0, 27, 20)):
        if v in by_v:
            a = by_v[v]["amplitude_deg"]
            tumbled = by_v[v]["status"] == "tumbled"
            rows.append(Row(f"LCO amplitude at {v:.0f} kt", f"psi {psi_p}, phi {phi_p} deg", lco_text(by_v[v]),
                            "no cycle" if tumbled else f"psi {a['psi'] - psi_p:+.1f}, phi {a['phi'] - phi_p:+.1f} deg",
                            "the cycle saturates where the rear cable pair collapses, so it follows the rear "
                            "cables' trim tension and falls with airspeed where the tunnel's rises; what settles "
                            "it: T1..T4 through the 80 kt cycle at >= 200 Hz with psi (the tension swing per "
                            "degree of yaw) and the data of the paper's Fig. 10; see \"Why the paper's limit "
                            "cycle is missed\""))
    r78 = by_v.get(80.0) or lco_rows[-1]
    rows.append(Row("roll-yaw relative phase; pitch at twice the LCO frequency", "180 deg; yes (from 78 kt)",
                    lco_text(r78) if r78["status"] == "tumbled" else
                    f"{r78['roll_yaw_phase_deg']:.0f} deg; {'yes' if r78['pitch_at_twice_lateral'] else 'no'} "
                    f"(ratio {r78['pitch_to_lateral_frequency_ratio']:.2f})", "", ""))

    # Fig. 13: frequency responses at 91 kt
    progress("hook frequency sweep at 91 kt (Fig. 13)")
    run = sweep_run_91kt(cfg, 120.0 if quick else 200.0)
    for out_name in ("phi_rad", "psi_rad"):
        frf = frequency_response(run.t_s, run.output("y_cmd_ft"), run.output(out_name))
        hm = model_response(lin91.sys, out_name, frf.omega_rad_s)
        j = cifer_cost(frf, hm)
        q = out_name.split("_")[0]
        figures.append(plot_frf(frf, hm, fig_dir / f"fig13_{q}_over_ycmd_91kt.png", f"{q}_L / Y_cmd at 91 kt",
                                "rad/ft"))
        near = (frf.omega_rad_s > 1.2) & (frf.omega_rad_s < 1.6)
        coh = float(np.mean(frf.coherence[near])) if near.any() else float("nan")
        rows.append(Row(f"{q}/Y_cmd coherence near the lateral pendulum (91 kt)", "well above 0.6",
                        f"{coh:.2f} (CIFER J vs our linear model {j:.0f})", "",
                        "the nonlinear response includes the LCO, which is not in the input's linear correlation"))
    return rows


def render(rows: list[Row], cfg: Config) -> str:
    lines = [BEGIN, "", f"## Isolated load: {cfg.load_name}, conex-jsb {__version__}", "",
             "Generated by `conex-jsb report --load " + cfg.load_name + " --out docs/`. Our model's estimated "
             "values (provenance `estimate` in the presets) are not calibrated unless the preset says so.", "",
             "| quantity | paper | ours | difference | why we differ |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.quantity} | {r.paper} | {r.ours} | {r.difference} | {r.why} |")
    lines += ["", "Figures (redone by the project):", "",
              "![Fig. 6](figures/fig06_trim.png)", "![Fig. 8](figures/fig08_lco.png)",
              "![Fig. 13 phi](figures/fig13_phi_over_ycmd_91kt.png)",
              "![Fig. 13 psi](figures/fig13_psi_over_ycmd_91kt.png)",
              "![Fig. 14](figures/fig14_eigenvectors_91kt.png)", "![Fig. 15](figures/fig15_root_locus.png)", "",
              END]
    return "\n".join(lines) + "\n"


CAL_BEGIN = "<!-- BEGIN conex-jsb report: calibration (generated from calibration.json; edit conex_jsb/analysis/report.py) -->"
CAL_END = "<!-- END conex-jsb report: calibration -->"
# The calibration whose fitted values the default presets hold, and the command that wrote it (run from the default
# of its day, the first calibration's, with the model-scale time base; docs/calibration.md).
CALIBRATION_FILE = "calibration-revised-physical.json"
CALIBRATION_COMMAND = ("conex-jsb calibrate --spec configs/calibration-revised-physical.toml --config "
                       "configs/unsteady-yaw-model-scale-seconds.toml --out docs/calibration-revised-physical.json")


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "none"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def compute_calibration(cal: dict, out_dir: Path, quick: bool = False, progress=_no_progress,
                        written: list[Path] | None = None) -> dict:
    """Each target and held-out number on the reference presets (before), the defaults (after) and the defaults
    with eq. (5) as printed (printed; docs/model.md: offered for comparison); the figure's path appended to
    ``written``."""
    from .calibrate import measure, parse_targets
    targets = parse_targets({r["target"]: {"paper": r["paper"], "tolerance": r["tolerance"]}
                             for r in cal["targets"]}).targets
    cfgs = {"before": (load_config("conex-2k-reference"), load_config("conex-4k-reference")),
            "after": (load_config("conex-2k"), load_config("conex-4k")),
            "printed": (printed_eq5(load_config("conex-2k")), printed_eq5(load_config("conex-4k")))}
    out: dict = {"targets": {}, "held_out": {}, "lco": {}}
    for when, (c2, c4) in cfgs.items():
        progress(f"calibration targets and held-out checks ({when})")
        out["targets"][when] = measure(c2, targets)
        checks, lco = held_out_checks(c2, c4, {"held_out": cal["held_out"]}, quick=quick)
        out["held_out"][when] = checks
        out["lco"][when] = lco
    path = plot_lco(out["lco"]["after"]["lco_2k"], out_dir / "figures" / "calibration_lco.png",
                    reference_rows=out["lco"]["before"]["lco_2k"],
                    aim_fraction=cal["held_out"]["lco_100kt_deg"]["aim_fraction"],
                    band_rad_s=(cal["held_out"]["lco_frequency_rad_s"]["low"],
                                cal["held_out"]["lco_frequency_rad_s"]["high"]),
                    rows_4k=out["lco"]["after"]["lco_4k"])
    if written is not None:
        written.append(path)
    return out


def render_calibration(cal: dict, measured: dict) -> str:
    """The calibration block: values, cost, time, identifiability, targets and held-out before/after."""
    ident = cal["identifiability"]["parameters"]
    lines = [CAL_BEGIN, "", "## Calibration: the default presets are the best bounded fit to the paper", "",
             f"Generated by `conex-jsb report` from `docs/{CALIBRATION_FILE}`, the result of",
             f"`{CALIBRATION_COMMAND}`. Before = the "
             "reference presets (`conex-2k-reference`, `conex-4k-reference`: the values before any calibration, "
             "full-scale time base, linear unsteady-yaw law); after = the defaults (`conex-2k`, `conex-4k`), which "
             "hold the fitted values rounded to 3 digits.", "",
             f"Fit: from `{cal.get('start_config', 'conex-2k-reference')}`, a global stage "
             f"({cal['global_points']} evaluations of differential evolution over the bounds), local bounded least "
             f"squares from the start and from the global optimum; {cal['evaluations']} model evaluations (trim, "
             f"linearisation at 91 kt, eigenvalues, ACH margins, slack speed"
             + (", the tunnel's LCO run" if any(r["target"].startswith("lco_") for r in cal["targets"]) else "")
             + f") in {cal['seconds']:.0f} s on one core "
             f"of the shared 2-core machine. Cost (sum of squared residuals in aims, the split file's weights): "
             f"{cal['cost_before']:.1f} at the start, {cal['cost_after']:.2f} at the optimum.", "",
             "| parameter | bounds | start | fitted | the targets |", "|---|---|---|---|---|"]
    for k, p in cal["parameters"].items():
        i = ident.get(k, {})
        verdict = i.get("verdict", "")
        if i.get("at_bound"):
            verdict += f" (at its {i['at_bound']} bound)"
        lines.append(f"| `{k}` | {_fmt(p['bounds'][0], 4)}-{_fmt(p['bounds'][1], 4)} | {_fmt(p['start'], 4)} | "
                     f"{_fmt(p['fitted'], 4)} | {verdict}, sd {i.get('sd_of_range', float('nan')):.2f} of the range |")
    pairs = cal["identifiability"].get("correlated_pairs", [])
    nod = cal["identifiability"].get("targets_without_derivative", [])
    lines += ["", "Identifiability (Jacobian of the residuals at the optimum, central differences over 1 % of each "
              "range): *pinned* = the targets fix it to better than 10 % of its range per aim of misfit, *free* = "
              "worse than 50 % or no sensitivity. "
              + (("Correlated pairs (|r| > 0.9): " + "; ".join(f"`{q['a']}` ~ `{q['b']}` ({q['correlation']:+.2f})"
                                                           for q in pairs) + ". ") if pairs else "No pair is "
                 "correlated above 0.9. ")
              + (("Weakest direction (the combination the targets see least): "
                  + ", ".join(f"`{k}` {w:+.2f}" for k, w in cal["identifiability"]["weakest_direction"].items())
                  + ". ") if cal["identifiability"].get("weakest_direction") else "")
              + (("Left out of the covariance (a jump nearby: python-control's margin pick changes crossover): "
                  + ", ".join(f"`{n}`" for n in nod) + ".") if nod else ""), "",
              "### Targets (fitted), before and after", "",
              "| target | paper | aim | before | after | within aim (after) |"
              + (" eq. (5) as printed (after) |" if "printed" in measured["targets"] else ""),
              "|---|---|---|---|---|---|" + ("---|" if "printed" in measured["targets"] else "")]
    for r in cal["targets"]:
        b, a = measured["targets"]["before"][r["target"]], measured["targets"]["after"][r["target"]]
        ok = math.isfinite(a) and abs(a - r["paper"]) <= r["tolerance"]
        p = measured["targets"].get("printed", {}).get(r["target"])
        lines.append(f"| {r['target']} | {r['paper']:g} | {r['tolerance']:.3g} | {_fmt(b)} | {_fmt(a)} | "
                     f"{'yes' if ok else '**no**'} |" + ("" if p is None else f" {_fmt(p)} |"))
    printed = measured["held_out"].get("printed")
    lines += ["", "### Held-out checks (never fitted), before and after", "",
              "| check | paper (aim) | before | after | within (after) |"
              + (" eq. (5) as printed (after) |" if printed else ""),
              "|---|---|---|---|---|" + ("---|" if printed else "")]
    after = {c.name: c for c in measured["held_out"]["after"]}
    pr = {c.name: c for c in printed} if printed else {}
    for c in measured["held_out"]["before"]:
        a = after[c.name]
        lines.append(f"| {c.name} | {c.paper} | {c.detail} | {a.detail} | {'yes' if a.within else '**no**'} |"
                     + (f" {pr[c.name].detail} ({'within' if pr[c.name].within else '**miss**'}) |" if pr else ""))
    if printed:
        lines += ["", "The last column: the defaults with `aero.unsteady_yaw.scaling = \"printed\"` (the paper's eq. 5 as "
                  "printed, model.md's comparison option; its targets' cost in the calibration was indistinguishable), "
                  f"run with a {1000 * PRINTED_EQ5_DT_S:.0f} ms step: its filter has a fast real pole (about -770 1/s at "
                  "80 kt) that the default 10 ms step cannot integrate."]
    lines += ["", "![LCO against airspeed](figures/calibration_lco.png)", ""]
    if cal.get("front"):
        lines += ["### Which targets pull against the roll-yaw growth", "",
                  "Local fits from the optimum with the weight of `roll_yaw_91kt_real_rad_s` multiplied:", "",
                  "| weight | roll-yaw real part | others' cost | the targets that give way (residual in aims) |",
                  "|---|---|---|---|"]
        for row in cal["front"]:
            worst = sorted(((abs(v), k) for k, v in row["residuals"].items()
                            if k != "roll_yaw_91kt_real_rad_s"), reverse=True)[:4]
            lines.append(f"| x{row['factor']:g} | {row['values']['roll_yaw_91kt_real_rad_s']:.3f} | "
                         f"{row['cost_of_others']:.1f} | "
                         + ", ".join(f"{k} {row['residuals'][k]:+.1f}" for _, k in worst) + " |")
        lines.append("")
    lines.append(CAL_END)
    return "\n".join(lines) + "\n"


def _replace_block(text: str, begin: str, end: str, block: str, after: str | None = None) -> str:
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        tail = rest.split(end, 1)[1].lstrip("\n")
        return head + block + ("\n" + tail if tail else "")
    if after is not None and after in text:   # right after another block
        head, tail = text.split(after, 1)
        return head + after + "\n\n" + block + tail
    lines = text.split("\n")        # first time: right under the title, above the other sections kept here
    at = next((i + 1 for i, line in enumerate(lines) if line.startswith("# ")), 0)
    return "\n".join(lines[:at] + ["", block.rstrip("\n"), ""] + lines[at:])


def write_report(cfg: Config, out_dir: Path, quick: bool = False, progress=_no_progress) -> list[Path]:
    """Write the isolated-load block for ``cfg`` and, when ``out_dir`` holds :data:`CALIBRATION_FILE`, the
    calibration block (targets and held-out checks on the reference presets and the defaults); ``progress(step)``
    is told each step. Returns every file written: ``paper-comparison.md``, then the figures."""
    import json
    out_dir.mkdir(parents=True, exist_ok=True)
    figures: list[Path] = []
    block = render(compute(cfg, out_dir, quick, progress, figures), cfg)
    path = out_dir / "paper-comparison.md"
    text = path.read_text() if path.exists() else "# Paper comparison\n\n"
    text = _replace_block(text, BEGIN, END, block)
    cal_path = out_dir / CALIBRATION_FILE
    if cal_path.exists():
        cal = json.loads(cal_path.read_text())
        text = _replace_block(text, CAL_BEGIN, CAL_END,
                              render_calibration(cal, compute_calibration(cal, out_dir, quick, progress, figures)),
                              after=END)
    tmp = path.with_suffix(".md.part")
    tmp.write_text(text)
    tmp.replace(path)
    return [path, *figures]
