"""What every ``conex-jsb`` subcommand shares: the configuration options, the ``--json`` summary on a clean
stdout, human messages and the progress bar. Below every command module (conex_jsb/cli.py and the
subpackages' ``cli.py`` import it; it imports none of them), so the command layer has no import cycle.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path

from .config import DEFAULT_LOAD, LOAD_PRESETS, load_config


class Parser(argparse.ArgumentParser):
    """The parser of ``conex-jsb`` and, through ``add_subparsers`` (which builds subparsers of its parent's
    class), of every subcommand: a bad choice, number or missing argument is one line on stderr naming the
    option, the value and what is allowed, with a pointer to ``--help`` instead of the usage block; exit 2."""

    def error(self, message: str):
        text = " ".join(message.split())        # one line, whatever argparse's message holds
        self.exit(2, f"{self.prog}: error: {text} (see '{self.prog} --help')\n")


def add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--load", default=DEFAULT_LOAD, choices=LOAD_PRESETS, help=f"load preset (default {DEFAULT_LOAD})")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="partial configuration whose values override the preset's")


def config_from(args, overrides: dict | None = None):
    """The effective configuration of a command's ``--load``/``--config`` and dotted-key ``overrides``."""
    return load_config(args.load, args.config, overrides)


def perturbations(texts) -> dict[str, float]:
    """``NAME_UNIT=VALUE`` texts (:func:`conex_jsb.sim.run.parse_perturbation`) summed by state, internal units."""
    from .sim.run import perturbation_states    # on use: the run module loads numba's kernels
    return perturbation_states(list(texts))


def add_long_command_args(p: argparse.ArgumentParser) -> None:
    """What every long command (a run, a sweep, a study, a validation, a calibration) takes: ``--no-progress``
    (no progress bar or progress messages) and ``--json`` (:func:`add_json_arg`)."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar or progress messages")
    add_json_arg(p)


def wrote(paths) -> str:
    """The line a command prints after writing ``paths`` (every file it wrote, in order): ``wrote a, b and c``."""
    names = [str(p) for p in paths]
    return "wrote " + (", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else "".join(names))


def add_json_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary on stdout (what was written, samples, status, key results); "
                        "messages go to stderr")
    p.set_defaults(json_summary=True)     # main() keeps stdout for emit_json's document alone


PLOT_FORMATS = (".png", ".pdf", ".svg", ".jpg", ".jpeg")      # what matplotlib writes, by the name's suffix


def add_plot_arg(p: argparse.ArgumentParser, what: str, default: str) -> None:
    """``--plot [FILE]``: ``what`` (a figure) into FILE, or bare into ``default`` (a name, or a pattern with
    ``{stem}``: the name of the run the command reads, beside it); resolved by :func:`plot_path`."""
    p.add_argument("--plot", type=Path, nargs="?", const=default, default=None, metavar="FILE.png",
                   help=f"{what}; bare: {default.replace('{stem}', 'RUN')}")


def plot_path(args, beside: Path | None = None) -> Path | None:
    """The checked file of ``--plot`` (``None`` when not asked for): the bare option's default name filled
    in beside ``beside`` (the run read), a name that is no image refused (``--plot RUN.csv`` before the run
    would take the run for the figure), the folder checked as every output's (:func:`check_output`)."""
    from .errors import OutputError
    from .outfile import check_output
    if args.plot is None:
        return None
    plot = Path(args.plot)
    if "{stem}" in str(plot):
        plot = (beside.parent if beside else Path(".")) / str(plot).format(stem=beside.stem if beside else "plot")
    if plot.suffix.lower() not in PLOT_FORMATS:
        raise OutputError(f"--plot {plot}: not a figure name; allowed: {', '.join(PLOT_FORMATS)} "
                          "(bare --plot goes after the positional arguments)")
    return check_output(plot, "--plot")


_json_stdout: int | None = None    # while a --json command runs: the real stdout (fd 1 points to stderr)


@contextlib.contextmanager
def stdout_for_json(enabled: bool):
    """While a --json command runs, send everything else written to stdout (including what C libraries such
    as JSBSim print) to stderr, so stdout carries only the JSON document of :func:`emit_json`."""
    global _json_stdout
    try:
        real = sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):   # a replaced sys.stdout (e.g. a test's capture)
        real = False
    if not (enabled and real):
        yield
        return
    sys.stdout.flush()
    _json_stdout = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(_json_stdout, 1)
        os.close(_json_stdout)
        _json_stdout = None


def emit_json(doc: dict) -> None:
    """Print a command's ``--json`` summary on stdout: one JSON object, no NaN (non-finite numbers -> null)."""
    from .outfile import json_safe
    text = json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n"
    sys.stdout.flush()
    if _json_stdout is not None:
        os.write(_json_stdout, text.encode())
    else:
        sys.stdout.write(text)
        sys.stdout.flush()


def say(args, text: str) -> None:
    """A human message: stdout, or stderr when the command prints a JSON summary."""
    print(text, file=sys.stderr if getattr(args, "json", False) is True else sys.stdout, flush=True)


def progress_bar(total_s: float, enabled: bool):
    """A rich progress bar over simulated seconds when stderr is a terminal; else a no-op."""
    if not enabled or not sys.stderr.isatty():
        return None, None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    bar = Progress(TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                   TimeRemainingColumn(), transient=True)
    task = bar.add_task("run", total=total_s)
    return bar, (lambda t: bar.update(task, completed=t))
