"""Analysis subcommands: ``trim``, ``modes``, ``freqresp``, ``lco``, ``report`` (thin: parse, call, print)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..cliutil import add_config_args, add_long_command_args, add_plot_arg, config_from, emit_json, plot_path, say
from ..schema import LOAD_AIRSPEED, Field, check
from ..units import from_internal, unit_kind
from .summary import LCO_WINDOW_S, run_config, settled_window_s


def _cmd_trim(args) -> int:
    from .plots import plot_trim
    from .trim import parse_range, slack_airspeed_kt, trim_sweep
    plot = plot_path(args)          # a --plot file that cannot be written fails before the work
    cfg = config_from(args)
    speeds = np.asarray(check("--airspeeds", parse_range(args.airspeeds).tolist(), Field("list", item=LOAD_AIRSPEED)))
    from ..load.linearize import linearize
    from .modes import modes
    points = trim_sweep(cfg, speeds)
    slack = slack_airspeed_kt(cfg)
    records = [{**p.record(), "unstable_modes": [m.name for m in modes(linearize(cfg, p.airspeed_kt)) if m.unstable]}
               for p in points]        # the linear model about each equilibrium: which of its modes grow
    if plot:
        say(args, f"wrote {plot_trim(records, plot, slack)}")
    if args.json:
        emit_json({"load": cfg.load_name, "trim": records, "slack_airspeed_kt": slack})
        return 0
    print(f"{cfg.load_name}: static equilibrium (hook force ratios g, cable angles and load pitch deg, "
          "cable tensions lb) and the linear model's unstable modes about it")
    print(f"{'airspeed_kt':>11} {'tau_fwd_g':>9} {'tau_rear_g':>10} {'theta_fwd_deg':>13} {'theta_rear_deg':>14} "
          f"{'T1_lb':>8} {'T3_lb':>8} {'theta_deg':>9}  unstable modes")
    for r in records:
        print(f"{r['airspeed_kt']:11.1f} {r['tau_fwd_g']:9.3f} {r['tau_rear_g']:10.3f} {r['theta_fwd_deg']:13.2f} "
              f"{r['theta_rear_deg']:14.2f} {r['T1_lb']:8.1f} {r['T3_lb']:8.1f} {r['theta_deg']:9.2f}  "
              + (", ".join(r["unstable_modes"]).upper() or "-"))
    print(f"rear cable slack at {slack:.2f} kt" if slack else "rear cables stay taut")
    return 0


def _cmd_modes(args) -> int:
    from ..load.linearize import linearize
    from .modes import modes
    from .plots import plot_eigenvectors
    plot = plot_path(args)
    cfg = config_from(args)
    check("--airspeed", args.airspeed, LOAD_AIRSPEED)
    lin = linearize(cfg, args.airspeed)
    ms = modes(lin)
    if plot:
        chosen = [m for m in ms if m.name in ("lateral pendulum", "roll-yaw coupled")] or ms[:2]
        say(args, f"wrote {plot_eigenvectors(chosen, plot)}")
    if args.json:
        emit_json({"load": cfg.load_name, "airspeed_kt": args.airspeed, "modes": [m.as_dict() for m in ms]})
        return 0
    unstable = [m.name for m in ms if m.unstable]
    print(f"{cfg.load_name} at {args.airspeed:g} kt: {len(ms)} modes, highest frequency first; eigenvalue "
          "real + imag j, rad/s; zeta: damping ratio; the four largest paper-normalised eigenvector weights")
    print(f"{'mode':36s} {'real_rad_s':>10} {'imag_rad_s':>11}  {'zeta':>12}  {'stability':9s}  largest weights")
    for m in ms:
        top = ", ".join(f"{k} {v:.2f}" for k, v in sorted(m.weights.items(), key=lambda kv: -kv[1])[:4])
        flag = "UNSTABLE" if m.unstable else "stable"
        print(f"{m.name:36s} {m.real_rad_s:10.4f} {m.imag_rad_s:+10.4f}j  zeta {m.damping:7.4f}  {flag:9s}  {top}")
    print(f"unstable (real part > 0: grows from any disturbance): {', '.join(unstable)}" if unstable
          else "every mode is stable")
    return 0


def _run_channel(run, name: str):
    """A run's channel named ``quantity_unit`` (or bare quantity) -> (internal values, unit)."""
    from ..runfile import QUANTITIES
    if name in QUANTITIES:
        quantity, unit = name, QUANTITIES[name][1]
    else:
        quantity, _, unit = name.rpartition("_")
        if quantity not in QUANTITIES:
            raise ValueError(f"channel '{name}' is not a run quantity with a unit (docs/model.md); e.g. phi_deg, y_cmd_ft")
        unit_kind(unit)
    if quantity not in run.channels:
        raise ValueError(f"channel '{name}' is not in {run.path}; it has: {', '.join(sorted(run.channels))}")
    return run.channels[quantity], unit


def run_airspeed_kt(run) -> float:
    from ..units import fps_to_kt
    if run.has("airspeed"):
        return float(fps_to_kt(np.mean(run.channels["airspeed"])))
    v = run.sidecar.get("run", {}).get("airspeed_kt")
    if v is None:
        raise ValueError(f"{run.path}: no airspeed column and no run.airspeed_kt in the sidecar")
    return float(v)


def _cmd_freqresp(args) -> int:
    from ..runfile import read_run
    from .freqresp import (COHERENCE_MIN, FrequencyResponse, align_phase_deg, cifer_cost, cifer_verdict,
                           frequency_response, model_response)
    from ..load.linearize import linearize
    from .plots import plot_frf
    plot = plot_path(args, Path(args.run))
    run = read_run(args.run)
    u, u_unit = _run_channel(run, args.input)
    y, y_unit = _run_channel(run, args.output)
    frf = frequency_response(run.t_s, u, y)
    # H in the named units: (y in its unit) / (u in its unit)
    factor = float(from_internal(1.0, y_unit)) / float(from_internal(1.0, u_unit))
    shown = FrequencyResponse(frf.omega_rad_s, frf.h * factor, frf.coherence)
    out = {"input": args.input, "output": args.output, "unit": f"{y_unit}/{u_unit}",
           "omega_rad_s": frf.omega_rad_s, "magnitude_db": shown.magnitude_db,
           "phase_deg": frf.phase_deg, "coherence": frf.coherence}
    model_h = None
    if not args.no_model:
        cfg = run_config(run)
        v_kt = run_airspeed_kt(run)
        lin = linearize(cfg, v_kt)
        out_name = _internal_output_name(args.output)
        model_h = model_response(lin.sys, out_name, frf.omega_rad_s)
        out["model_airspeed_kt"] = v_kt
        out["model_magnitude_db"] = 20 * np.log10(np.abs(model_h * factor))
        out["model_phase_deg"] = align_phase_deg(frf.phase_deg, FrequencyResponse(
            frf.omega_rad_s, model_h, frf.coherence).phase_deg, frf.coherence >= COHERENCE_MIN)
        out["cifer_cost_J"] = cifer_cost(frf, model_h)
        out["cifer_verdict"] = cifer_verdict(out["cifer_cost_J"])
    if plot:
        say(args, "wrote " + str(plot_frf(shown, None if model_h is None else model_h * factor, plot,
                                          f"{args.output} / {args.input}", f"{y_unit}/{u_unit}")))
    if args.json:
        emit_json(out)
    else:
        j = out.get("cifer_cost_J")
        print(f"{args.output}/{args.input}: {len(frf.omega_rad_s)} points, coherence >= {COHERENCE_MIN:g} at "
              f"{int(np.sum(frf.coherence >= COHERENCE_MIN))}"
              + (f"; CIFER cost J = {j:.1f} against the linear model at {out['model_airspeed_kt']:g} kt: "
                 f"{out['cifer_verdict']}" if j is not None else ""))
    return 0


def _internal_output_name(column: str) -> str:
    from ..runfile import QUANTITIES
    from ..load.linearize import OUTPUTS
    quantity = column if column in QUANTITIES else column.rpartition("_")[0]
    for name in OUTPUTS:
        if name.rpartition("_")[0] == quantity:
            return name
    raise ValueError(f"the linear model has no output '{column}'; it has: {', '.join(OUTPUTS)}")


def _cmd_lco(args) -> int:
    from ..runfile import read_run
    from .lco import lco_analysis, run_tumble
    run = read_run(args.run)
    tumble = run_tumble(run, run_config(run).sim.tumble_yaw_deg)
    if tumble is not None:                  # a tumble is a result, never an amplitude
        if args.json:
            emit_json({"status": "tumbled", **tumble})
        else:
            print(f"no limit cycle: the load {tumble['verdict']}")
        return 0
    window_s, note = (args.window, None) if args.window is not None else settled_window_s(run)
    res = lco_analysis(run.t_s, run.channels, window_s).as_dict()
    if note:
        say(args, f"note: {note}")
    if args.json:
        emit_json(res)
    else:
        a, w_rad_s = res["amplitude_deg"], res["lco_frequency_rad_s"]
        head = (f"LCO over {res['window_s'][0]:.1f}-{res['window_s'][1]:.1f} s: psi {a['psi']:.2f} deg, "
                f"phi {a['phi']:.2f} deg, theta {a['theta']:.2f} deg")
        if not np.isfinite(w_rad_s):
            print(f"{head}; no oscillation in the window (no frequency, no roll-yaw phase)")
        else:
            print(f"{head} at {w_rad_s:.2f} rad/s; roll-yaw phase {res['roll_yaw_phase_deg']:.0f} deg; "
                  f"pitch at twice: {res['pitch_at_twice_lateral']}")
    return 0


def _cmd_report(args) -> int:
    import sys

    from ..cliutil import wrote
    from ..outfile import check_output_dir
    from .report import write_report
    check_output_dir(args.out)
    cfg = config_from(args)

    def progress(step: str) -> None:
        if not args.no_progress:
            print(f"report: {step}", file=sys.stderr, flush=True)
    if args.lco_figure is not None:          # that part alone: the other blocks of the file are kept
        from .lco_speed import write
        written = write(args.lco_figure, Path(args.out), progress)
    else:
        written = write_report(cfg, Path(args.out), quick=args.quick, progress=progress)
    if args.json:
        emit_json({"load": cfg.load_name, "quick": args.quick, "written": [str(p) for p in written]})
    else:
        print(wrote(written))
    return 0


def _parse_param(text: str) -> tuple[str, float, float]:
    key, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(":")
    try:
        if not (sep and sep2):
            raise ValueError
        return key.strip(), float(lo), float(hi)
    except ValueError:
        raise ValueError(f"--param {text!r}: expected KEY=LOW:HIGH, e.g. aero.cd_x=1.05:2.6") from None


def _cmd_calibrate(args) -> int:
    from rich.progress import Progress, TextColumn
    from ..config import DEFAULT_LOAD, load_config
    from .calibrate import calibrate, load_targets, read_spec, run_spec
    spec = None
    if args.spec is None and not args.param:
        raise ValueError("calibrate: give --param KEY=LOW:HIGH (with --targets) or --spec FILE.toml")
    if args.out is not None:
        from ..outfile import check_output
        check_output(args.out)             # before the fit: a missing folder is one line, never created
    with Progress(TextColumn("{task.description}"), transient=True, disable=args.json or args.no_progress) as bar:
        task = bar.add_task("calibrating")
        n = [0]

        def progress(x, c):
            n[0] += 1
            bar.update(task, description=f"evaluation {n[0]}: cost {c:.4g}")
        if args.spec is not None:
            spec = read_spec(args.spec)
            cfg = None
            if args.config is not None or args.load != DEFAULT_LOAD:
                cfg = load_config(args.load, args.config, overrides=spec.fixed)
            cal = run_spec(spec, cfg, on_eval=progress, local_only=args.local_only, starts=args.starts)
        else:
            if not args.targets:
                raise ValueError("calibrate: --param needs --targets FILE.toml")
            cfg = config_from(args)
            params = [_parse_param(p) for p in args.param]
            tset = load_targets(*args.targets)
            cal = calibrate(cfg, [p[0] for p in params], [(p[1], p[2]) for p in params], tset.targets,
                            tset.skipped, on_eval=progress, starts=args.starts or 0, local_only=args.local_only)
    out = cal.as_dict()
    if args.out is not None:
        from ..outfile import json_safe           # JSON holds no NaN: a number that is not finite is null
        args.out.write_text(json.dumps(json_safe(out), indent=1, allow_nan=False) + "\n")
    if args.json:
        emit_json(out)
        return 0
    for k, v in out["parameters"].items():
        verdict = out["identifiability"].get("parameters", {}).get(k, {})
        note = f"  [{verdict['verdict']}{', at ' + verdict['at_bound'] + ' bound' if verdict.get('at_bound') else ''}]" \
            if verdict else ""
        print(f"{k}: {v['start']:.6g} -> {v['fitted']:.6g}{note}")
    print(f"cost (sum of squared residuals in tolerances): {out['cost_before']:.4g} -> {out['cost_after']:.4g}"
          f" ({out['evaluations']} evaluations, {out['seconds']:.0f} s)")
    print(f"{'target':<48} {'paper':>9} {'tol':>7} {'before':>9} {'after':>9}  within")
    for r in out["targets"]:
        print(f"{r['target']:<48} {r['paper']:9.4g} {r['tolerance']:7.3g} {r['before']:9.4g} {r['after']:9.4g}  "
              f"{'yes' if r['within_after'] else 'NO'}")
    for pair in out["identifiability"].get("correlated_pairs", []):
        print(f"correlated: {pair['a']} ~ {pair['b']} ({pair['correlation']:+.2f})")
    for row in out.get("front", []):
        worst = sorted(((abs(v), k) for k, v in row["residuals"].items()), reverse=True)[:3]
        print(f"front: weight x{row['factor']:g} on {spec.front_target}: residual {row['residual']:+.2f} aims, "
              f"others' cost {row['cost_of_others']:.3g}; worst: "
              + ", ".join(f"{k} {row['residuals'][k]:+.2f}" for _, k in worst))
    for name, why in out["skipped"].items():
        print(f"skipped {name}: {why}")
    return 0


def add_analysis_parsers(sub) -> None:
    p = sub.add_parser("trim", help="static equilibrium against airspeed (paper Fig. 6) and the slack airspeed")
    add_config_args(p)
    p.add_argument("--airspeeds", default="0:150:5", help="START:STOP:STEP or V1,V2,... in kt")
    p.add_argument("--json", action="store_true")
    add_plot_arg(p, "write a Fig. 6 style plot", "trim.png")
    p.set_defaults(func=_cmd_trim)

    p = sub.add_parser("modes", help="eigenvalues, damping, paper-normalised weights and mode names")
    add_config_args(p)
    p.add_argument("--airspeed", type=float, default=91.0, help="kt")
    p.add_argument("--json", action="store_true")
    add_plot_arg(p, "eigenvector plot in the style of Fig. 14", "modes.png")
    p.set_defaults(func=_cmd_modes)

    p = sub.add_parser("freqresp", help="frequency response with coherence from a run (CSV or Parquet + sidecar)")
    p.add_argument("run", type=Path, help="the run: .csv or .parquet, its .toml sidecar beside it")
    p.add_argument("--input", default="y_cmd", help="input channel, e.g. y_cmd or y_cmd_ft")
    p.add_argument("--output", default="phi_deg", help="output channel with its unit, e.g. phi_deg")
    p.add_argument("--no-model", action="store_true", help="do not overlay the linear model")
    p.add_argument("--json", action="store_true")
    add_plot_arg(p, "Bode plot with coherence", "{stem}_freqresp.png")
    p.set_defaults(func=_cmd_freqresp)

    p = sub.add_parser("lco", help="limit-cycle amplitude, frequency and phase from a run")
    p.add_argument("run", type=Path, help="the run: .csv or .parquet, its .toml sidecar beside it")
    p.add_argument("--window", type=float, default=None,
                   help=f"analyse the last WINDOW seconds (default {LCO_WINDOW_S:g}, cut to start once the run's "
                        "controllers have settled: controllers.design.settling_s after the last switch)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_lco)

    p = sub.add_parser("calibrate", help="fit estimated config values to reference targets (least squares)")
    add_config_args(p)
    p.add_argument("--param", action="append", default=[], metavar="KEY=LOW:HIGH",
                   help="a scalar config value to fit and its bounds; repeat for more")
    p.add_argument("--targets", type=Path, action="append", default=[],
                   help="targets TOML (tests/data/paper_targets.toml's format, or a calibration split file's "
                        "[targets]); repeat to fit several files at once")
    p.add_argument("--spec", type=Path, default=None,
                   help="a calibration spec (configs/calibration.toml): parameters, bounds, targets, global stage")
    p.add_argument("--starts", type=int, default=None,
                   help="Latin hypercube points of the global stage (default: the spec's, or a grid for 1-2 keys)")
    p.add_argument("--local-only", action="store_true",
                   help="only the final local stage, from the configuration's values (reproduces a shipped fit)")
    p.add_argument("--out", type=Path, default=None, help="also write the result as JSON to this file")
    add_long_command_args(p)
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("report", help="reproduce the paper's results and write docs/paper-comparison.md")
    add_config_args(p)
    p.add_argument("--out", type=Path, default=Path("docs"))
    p.add_argument("--quick", action="store_true", help="fewer and shorter nonlinear runs")
    p.add_argument("--lco-figure", type=Path, default=None, metavar="SPEC.toml",
                   help="only the held-out picture: the tunnel LCO amplitude against airspeed of the spec's models "
                        "beside the paper's Fig. 2 (configs/heldout-lco.toml), its figure, data and block")
    add_long_command_args(p)
    p.set_defaults(func=_cmd_report)

