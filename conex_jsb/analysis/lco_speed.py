"""The held-out picture: the tunnel's limit-cycle amplitude (psi, phi) against airspeed for several models, beside
the paper's Fig. 2 (its onset, its 80 and 100 kt amplitudes with their aims, the rear cables' slack and the
catastrophic cycle that stopped the test). Nothing here is fitted: the amplitudes are measured by the protocol
the calibration's LCO target uses (:data:`.calibrate.LCO_DURATION_S` from psi + :data:`.calibrate.LCO_PERTURB_PSI_DEG`,
the last :data:`.calibrate.LCO_WINDOW_S` analysed), one batch of tunnel runs (:func:`conex_jsb.sim.batch.run_batch`).

A run whose load tumbled (yawed past ``sim.tumble_yaw_deg``) is a row with its time and no amplitude; the figure
draws it as a tumble mark, never as an amplitude.

The spec (``configs/heldout-lco.toml``): the speeds, the paper's numbers (``paper``: the paper's results file,
``split``: the calibration split whose aims judge them) and the models, each the default preset or a calibration
result (``calibrate --out`` JSON with its spec and ``--config``). Paths are relative to the spec.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from ..config import DEFAULT_LOAD, LOAD_PRESETS, Config, load_config
from ..outfile import json_safe
from ..schema import LOAD_AIRSPEED, Field, check_table, read_toml
from .calibrate import LCO_DURATION_S, LCO_PERTURB_PSI_DEG, LCO_WINDOW_S, _overrides, lco_rows, read_spec
from .heldout import ach_acceptance, ach_cut, coherence_at_lateral_pendulum
from .report import CAL_END, _replace_block as replace_block

FIGURE_FIELDS = {"speeds_kt": Field("list", required=True, min_length=2, order="increasing", item=LOAD_AIRSPEED),
                 "paper": Field("str", required=True), "split": Field("str", required=True),
                 "load": Field("str", DEFAULT_LOAD, choices=LOAD_PRESETS)}
MODEL_FIELDS = {"calibration": Field("str", None), "spec": Field("str", None), "config": Field("str", None)}
CLOSED_LOOP_CHECKS = ("ach_acceptance_kt", "coherence_phi_ycmd_lateral_pendulum_91kt")   # the split's names
HOOK_AT_STOP = 0.99   # choice: the ACH's hook command counts as on its stop from this fraction of its travel
SLACK_SHOWN = 0.5     # choice: a point drawn open when a cable is slack more than this fraction of the window


@dataclass
class FigureSpec:
    path: Path
    speeds_kt: list[float]
    load: str
    paper: dict          # the paper's Fig. 2 numbers and their aims (:func:`paper_fig2`)
    held_out: dict       # the split's closed-loop and frequency-response checks (:data:`CLOSED_LOOP_CHECKS`)
    models: dict         # name -> {"calibration", "spec", "config"} paths (None: the preset as shipped)


def read_figure_spec(path: str | Path) -> FigureSpec:
    """The spec file, checked (one-line ConfigError naming the key); its paths resolved against its folder."""
    path = Path(path)
    src = str(path)
    tree = read_toml(path, "figure spec")
    fig = check_table("figure", tree.get("figure", {}), FIGURE_FIELDS, src)
    models = {}
    for name, table in tree.get("models", {}).items():
        m = check_table(f"models.{name}", table, MODEL_FIELDS, src)
        models[name] = {k: (None if v is None else path.parent / v) for k, v in m.items()}
    split = tomllib.loads((path.parent / fig["split"]).read_text())["held_out"]
    return FigureSpec(path, [float(v) for v in fig["speeds_kt"]], fig["load"],
                      paper_fig2(path.parent / fig["paper"], path.parent / fig["split"]),
                      {k: split[k] for k in CLOSED_LOOP_CHECKS}, models)


def paper_fig2(results_path: Path, split_path: Path) -> dict:
    """The paper's Fig. 2 numbers (its results file, ``[tunnel.conex_2k]``) with the split's aims: onset kt and
    its aim, the 80 and 100 kt amplitudes (deg) and their aim fraction, the tunnel's rear-cable slack speed (where
    the catastrophic cycle stopped the test) and the frequency band."""
    tunnel = tomllib.loads(results_path.read_text())["tunnel"]["conex_2k"]
    split = tomllib.loads(split_path.read_text())
    everything = {**split["targets"], **split["held_out"]}
    return {"onset_kt": tunnel["lco_onset_kt"], "onset_aim_kt": everything["roll_yaw_onset_kt"]["aim"],
            "points": {80.0: {q: tunnel["lco_80kt_deg"][q] for q in ("psi", "phi")},
                       100.0: {q: tunnel["lco_100kt_deg"][q] for q in ("psi", "phi")}},
            "aim_fraction": {80.0: everything["lco_80kt_deg"]["aim_fraction"],
                             100.0: everything["lco_100kt_deg"]["aim_fraction"]},
            "slack_kt": tunnel["rear_cable_slack_kt"], "frequency_band_rad_s": list(tunnel["lco_frequency_rad_s"])}


def fitted_config(spec_path: str | Path, result_path: str | Path, load: str | None = None,
                  config_file: str | Path | None = None) -> Config:
    """The configuration a calibration result describes: the spec's start preset (or ``load``: then the fitted
    ``load.*`` values are left out) with ``config_file`` (the one the calibration was run with), the spec's fixed
    choices and the fitted values."""
    spec = read_spec(spec_path)
    fitted = {k: v["fitted"] for k, v in json.loads(Path(result_path).read_text())["parameters"].items()
              if load is None or not k.startswith("load.")}
    cfg = load_config(load or spec.load, config_file, overrides=spec.fixed)
    return cfg.replace(_overrides(cfg, list(fitted), list(fitted.values())))


def model_configs(spec: FigureSpec) -> dict[str, Config]:
    out = {}
    for name, m in spec.models.items():
        if m["calibration"] is None:
            out[name] = load_config(spec.load, m["config"])
        else:
            out[name] = fitted_config(m["spec"], m["calibration"], None if spec.load == "conex-2k" else spec.load,
                                      m["config"])
    return out


def compute(spec: FigureSpec) -> dict:
    """The figure's data: the spec's paper numbers and, per model, its rows over the spec's speeds."""
    cfgs = model_configs(spec)
    rows = lco_rows(list(cfgs.values()), spec.speeds_kt)
    checks = {name: {c.name: {"paper": c.paper, "measured": c.measured, "within": c.within, "detail": c.detail}
                     for c in closed_loop_checks(cfg, spec.held_out)} for name, cfg in cfgs.items()}
    return {"load": spec.load, "speeds_kt": spec.speeds_kt, "held_out": checks,
            "protocol": {"duration_s": LCO_DURATION_S, "perturb_psi_deg": LCO_PERTURB_PSI_DEG,
                         "window_s": LCO_WINDOW_S},
            "paper": {**spec.paper, "points": {f"{v:g}": p for v, p in spec.paper["points"].items()},
                      "aim_fraction": {f"{v:g}": f for v, f in spec.paper["aim_fraction"].items()}},
            "models": dict(zip(cfgs, rows))}


def closed_loop_checks(cfg: Config, held_out: dict) -> list:
    """The split's held-out ACH acceptance (the paper's lagged-roll gains, unscheduled, switched on into the
    developed cycle at each of its speeds: :func:`.heldout.ach_cut`) and the phi/Y_cmd coherence near the lateral
    pendulum at 91 kt (paper Fig. 13's sweep: :func:`.heldout.coherence_at_lateral_pendulum`) on ``cfg``."""
    ach = held_out["ach_acceptance_kt"]
    cuts = [ach_cut(cfg, float(v)) for v in ach["speeds"]]
    check = ach_acceptance(cuts, ach)
    stopped = [f"{c['airspeed_kt']:g}" for c in cuts if c["y_cmd_max_ft"] >= HOOK_AT_STOP * c["travel_limit_ft"]]
    if stopped:
        check = replace(check, detail=f"{check.detail}; the hook reaches its {cuts[0]['travel_limit_ft']:g} ft stop "
                                      f"at {', '.join(stopped)} kt")
    return [check, coherence_at_lateral_pendulum(cfg, held_out["coherence_phi_ycmd_lateral_pendulum_91kt"])]


def plot(data: dict, path: str | Path) -> Path:
    """psi and phi amplitude against airspeed, one line per model; a tumble as an x on the panel's top edge
    (no amplitude); the paper's points with their aims as error bars, its onset (with its aim as a band) and the
    rear cables' slack with the catastrophic cycle beyond it shaded."""
    from matplotlib.transforms import blended_transform_factory
    from .plots import pyplot, save_figure
    plt = pyplot()
    paper = data["paper"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    lo, hi = data["speeds_kt"][0] - 2.5, data["speeds_kt"][-1] + 2.5
    for ax, q in zip(axes, ("psi", "phi")):
        top = 1.15 * max([paper["points"][k][q] * (1 + paper["aim_fraction"][k]) for k in paper["points"]]
                         + [r["amplitude_deg"][q] for rows in data["models"].values() for r in rows
                            if r["status"] == "ok"])
        edge = blended_transform_factory(ax.transData, ax.transAxes)
        ax.axvspan(paper["onset_kt"] - paper["onset_aim_kt"], paper["onset_kt"] + paper["onset_aim_kt"],
                   color="0.85", zorder=0)
        ax.axvline(paper["onset_kt"], color="0.4", lw=1, ls="--", zorder=1)
        ax.text(paper["onset_kt"], 0.97, f" paper: onset {paper['onset_kt']:g} kt (aim +-{paper['onset_aim_kt']:g})",
                transform=edge, va="top", ha="left", fontsize=8, color="0.3")
        ax.axvspan(paper["slack_kt"], hi, color="#f4cccc", zorder=0)
        ax.text(paper["slack_kt"] + 0.4, 0.03, f"paper: slack {paper['slack_kt']:g} kt, test stopped",
                transform=edge, rotation=90, va="bottom", ha="left", fontsize=7,
                color="#990000", bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1})
        for i, (name, rows) in enumerate(data["models"].items()):
            colour = f"C{i}"
            ok = [r for r in rows if r["status"] == "ok"]
            v = [r["airspeed_kt"] for r in rows]
            amp = [r["amplitude_deg"][q] if r["status"] == "ok" else math.nan for r in rows]
            ax.plot(v, amp, "-", color=colour, label=name if ok else None)
            slack = [r.get("slack_fraction") is not None and r["slack_fraction"] > SLACK_SHOWN for r in rows]
            for hollow in (False, True):
                pts = [(x, a) for x, a, s_ in zip(v, amp, slack) if s_ == hollow]
                if pts:
                    ax.plot(*zip(*pts), "o", color=colour, ms=5, mfc="white" if hollow else colour)
            tumbles = [r["airspeed_kt"] for r in rows if r["status"] != "ok"]
            if tumbles:
                ax.plot(tumbles, [0.985] * len(tumbles), "x", color=colour, ms=9, mew=2.2, transform=edge,
                        clip_on=False, label=f"{name}: tumbled (no amplitude)")
        kts = sorted(paper["points"], key=float)
        ax.errorbar([float(k) for k in kts], [paper["points"][k][q] for k in kts],
                    yerr=[paper["points"][k][q] * paper["aim_fraction"][k] for k in kts], fmt="s", color="k",
                    ms=7, capsize=5, lw=1.5, zorder=5, label="paper Fig. 2 (aim)")
        ax.set_ylim(0, top)
        ax.set_xlim(lo, hi)
        ax.set_ylabel(f"{q} amplitude, deg")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("tunnel airspeed, kt (full scale)")
    p = data["protocol"]
    axes[0].set_title(f"Tunnel limit cycle against airspeed, {data['load']}: held out, never fitted (80 kt is a\n"
                      f"target of the fits); {p['duration_s']:g} s runs from psi + {p['perturb_psi_deg']:g} deg, "
                      f"half peak-to-peak over the last {p['window_s']:g} s", fontsize=10)
    axes[0].plot([], [], "o", color="0.3", mfc="white", label=f"open marker: a cable slack over "
                 f"{100 * SLACK_SHOWN:.0f} % of the window")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.025 * math.ceil(len(labels) / 2), 1, 1))
    return save_figure(fig, path)


def row_text(row: dict | None) -> str:
    """One row as a table cell: psi / phi deg, the tumble with its time, or the failure."""
    if row is None:
        return "-"
    if row["status"] == "tumbled":
        return f"tumbled at t = {row['t_tumble_s']:.1f} s"
    if row["status"] != "ok":
        return "no result"
    a = row["amplitude_deg"]
    slack = row.get("slack_fraction") is not None and row["slack_fraction"] > SLACK_SHOWN
    return f"{a['psi']:.1f} / {a['phi']:.1f}" + (" *slack*" if slack else "")


BEGIN = "<!-- BEGIN conex-jsb report: LCO against airspeed (generated; edit conex_jsb/analysis/lco_speed.py) -->"
END = "<!-- END conex-jsb report: LCO against airspeed -->"


def render(data: dict, spec_name: str, json_name: str, figure_name: str) -> str:
    """The docs block: the command, the table of psi / phi per model at the paper's speeds and every tenth kt,
    and the figure."""
    paper = data["paper"]
    shown = [v for v in data["speeds_kt"] if v % 10 == 0 or f"{v:g}" in paper["points"]]
    head = "| model | " + " | ".join(f"{v:g} kt" for v in shown) + " |"
    lines = [BEGIN, "", "## The held-out picture: the limit cycle against airspeed", "",
             f"Generated by `conex-jsb report --lco-figure {spec_name} --out docs/` (its data in [{json_name}]"
             f"({json_name})), never fitted except the 80 kt amplitude, a target of the revised fits (the default among them) "
             f"(`docs/calibration.md`). psi / phi amplitude in deg, half peak-to-peak over the last "
             f"{data['protocol']['window_s']:g} s of {data['protocol']['duration_s']:g} s runs from psi + "
             f"{data['protocol']['perturb_psi_deg']:g} deg (the calibration's LCO target's protocol); a tumbled run "
             "has no amplitude; *slack*: a cable slack more than half the window.", "",
             head, "|---|" + "---|" * len(shown)]
    cells = ["paper Fig. 2"]
    for v in shown:
        pt = paper["points"].get(f"{v:g}")
        cells.append(f"{pt['psi']:g} / {pt['phi']:g} +- {100 * paper['aim_fraction'][f'{v:g}']:.0f} %" if pt
                     else ("onset" if v == paper["onset_kt"] else ""))
    lines.append("| " + " | ".join(cells) + " |")
    for name, rows in data["models"].items():
        by_v = {r["airspeed_kt"]: r for r in rows}
        lines.append(f"| {name} | " + " | ".join(row_text(by_v.get(v)) for v in shown) + " |")
    lines += ["", f"The paper's rear cables went slack at {paper['slack_kt']:g} kt in the tunnel, where the "
              "catastrophic cycle stopped the test (shaded).", "", f"![LCO against airspeed]({figure_name})", ""]
    checks = data.get("held_out", {})
    if checks:
        first = next(iter(checks.values()))
        lines += ["Held out on the same models (never fitted): the paper's ACH gains (lagged roll, eq. 6, "
                  "unscheduled) switched on at 90 s into the developed cycle, the cut of psi and phi 20-30 s later "
                  "(the smaller of the two; judged only where the cycle exceeds 2 deg before); the phi/Y_cmd "
                  "coherence near the lateral pendulum (1.2-1.6 rad/s) of paper Fig. 13's 200 s hook sweep at 91 kt.",
                  "", "| model | " + " | ".join(f"{k} ({first[k]['paper']})" for k in first) + " |",
                  "|---|" + "---|" * len(first)]
        for name, by_check in checks.items():
            lines.append(f"| {name} | " + " | ".join(f"{c['detail']}: {'within' if c['within'] else '**miss**'}"
                                                    for c in by_check.values()) + " |")
        lines.append("")
    lines.append(END)
    return "\n".join(lines) + "\n"


RESULT_FILE = Path("results") / "heldout_lco.json"
FIGURE_FILE = Path("figures") / "heldout_lco.png"


def write(spec_path: str | Path, out_dir: Path, progress=None) -> list[Path]:
    """Run the spec, write its JSON and figure into ``out_dir`` and its block into ``out_dir/paper-comparison.md``
    (the rest of the file kept). Returns the files written."""
    spec = read_figure_spec(spec_path)
    if progress:
        progress(f"LCO against airspeed: {len(spec.models)} models x {len(spec.speeds_kt)} speeds; the ACH at "
                 f"{len(spec.held_out['ach_acceptance_kt']['speeds'])} speeds and the 91 kt sweep on each")
    data = compute(spec)
    result, figure, doc = out_dir / RESULT_FILE, out_dir / FIGURE_FILE, out_dir / "paper-comparison.md"
    result.parent.mkdir(parents=True, exist_ok=True)
    result.write_text(json.dumps(json_safe(data), indent=1, allow_nan=False) + "\n")
    plot(data, figure)
    text = doc.read_text() if doc.exists() else "# Paper comparison\n\n"
    text = replace_block(text, BEGIN, END, render(data, str(spec_path), str(RESULT_FILE), str(FIGURE_FILE)),
                         after=CAL_END)
    part = doc.with_suffix(".md.part")          # the page is replaced whole, never left half written
    part.write_text(text)
    part.replace(doc)
    return [doc, result, figure]
