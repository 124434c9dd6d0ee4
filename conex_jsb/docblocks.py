"""The README's and docs' measured blocks, rendered from the result files committed in ``docs/results/``, and
the README's tour, read back so that a test can run it.

* ``docs/results/sweep.json``: the report of the default ``conex-jsb sweep`` (written by ``conex-jsb sweep --out
  docs/results/sweep.json``, unchanged). It gives the README's result paragraph and docs/host.md's table.
* ``docs/results/timings.json``: the measured wall and CPU time of each tour command, with the machine and its
  load (written by ``bench/bench_tour.py``).

``python -m conex_jsb.docblocks`` rewrites every block between its markers; ``tests/test_readme.py`` checks the
committed files equal this rendering and cross-checks a cheap part against a fresh run. The text between the
markers is generated: edit this module, never the block.
"""

from __future__ import annotations

import json
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

SWEEP_FILE = Path("docs/results/sweep.json")
TIMINGS_FILE = Path("docs/results/timings.json")
OPEN, ACH, BOTH = "open loop", "ACH", "ACH + cable length"
# the open-loop speeds the README's sentence names (a choice of what to show; every speed is in docs/host.md)
SHOWN_KT = (30.0, 40.0, 60.0, 80.0, 100.0)


def _markers(name: str) -> tuple[str, str]:
    return (f"<!-- BEGIN generated: {name} (python -m conex_jsb.docblocks; edit conex_jsb/docblocks.py) -->",
            f"<!-- END generated: {name} -->")


def _amp(v: float) -> str:
    """An amplitude as the docs print it: two decimals below 10, one below 100, none above."""
    return f"{v:.2f}" if abs(v) < 10 else f"{v:.1f}" if abs(v) < 100 else f"{v:.0f}"


def _kt(v: float) -> str:
    return f"{v:g}"


def _rows(doc: dict) -> dict[str, dict[float, dict]]:
    out: dict[str, dict[float, dict]] = {}
    for r in doc["rows"]:
        if r.get("status") == "ok":
            out.setdefault(r["mode"], {})[float(r["airspeed_kt"])] = r
    return out


def _slack_kt(doc: dict, mode: str) -> float | None:
    return doc["summary"][mode]["rear_cable_slack_speed_kt"]


def _taut(rows: dict[float, dict], slack_kt: float | None) -> list[float]:
    return sorted(v for v in rows if slack_kt is None or v < slack_kt)


def _slack_region(doc: dict, rows: dict[str, dict[float, dict]], modes) -> list[dict]:
    """The flown (not tumbled) speeds at or above each mode's first rear-cable slack."""
    return [r for m in modes for v, r in rows[m].items() if _slack_kt(doc, m) is not None and v >= _slack_kt(doc, m)]


def _tumbled(doc: dict) -> dict[str, list[float]]:
    """Per mode, the speeds whose load tumbled (the row's own ``status``, the sweep's criterion: the load's yaw
    from the aircraft's heading past ``sim.tumble_yaw_deg``): a tumble is a result, never an amplitude."""
    out: dict[str, list[float]] = {}
    for r in doc["rows"]:
        if r.get("status") == "tumbled":
            out.setdefault(r["mode"], []).append(float(r["airspeed_kt"]))
    return {m: sorted(v) for m, v in out.items()}


def _speeds(v: list[float]) -> str:
    return ", ".join(_kt(x) for x in v)


def sweep_paragraph(doc: dict) -> str:
    """What the default sweep found, in words, every number from ``doc`` (the sweep's JSON report)."""
    rows = _rows(doc)
    slack = {m: _slack_kt(doc, m) for m in (OPEN, ACH, BOTH)}
    o, a, b = rows[OPEN], rows[ACH], rows[BOTH]
    taut_open = _taut(o, slack[OPEN])
    lo, hi = taut_open[0], taut_open[-1]
    shown = [v for v in SHOWN_KT if v in o and v in taut_open]
    peak_kt = max(taut_open, key=lambda v: o[v]["psi_amp_deg"])

    def worst(mode_rows, speeds):
        v = max(speeds, key=lambda s: mode_rows[s]["psi_amp_deg"])
        return mode_rows[v]["psi_amp_deg"], v

    a_max, a_at = worst(a, taut_open)
    b_max, b_at = worst(b, taut_open)
    beyond_a = [v for v in _taut(a, slack[ACH]) if v > hi]
    beyond_b = [v for v in _taut(b, slack[BOTH]) if v > hi]
    region = _slack_region(doc, rows, (OPEN, ACH, BOTH))
    controlled = _slack_region(doc, rows, (ACH, BOTH))
    travel = doc["meta"]["controllers"][ACH]["ach"]["travel_limit_ft"]

    def listed(mode_rows, speeds, key, fmt=_amp):
        return " / ".join(fmt(mode_rows[v][key]) for v in speeds)

    def slack_text(m):
        if slack[m] is not None:
            return f"{_kt(slack[m])} kt"
        first_tumble = doc["summary"][m].get("tumbled_from_kt")
        return (f"none before the load tumbles at {_kt(first_tumble)} kt" if first_tumble is not None
                else "none up to " + _kt(max(rows[m])) + " kt")

    quiet = [v for v in taut_open if v < shown[0]]
    parts = [
        f"Open loop the rear cables stay taut up to {_kt(hi)} kt, and the load's roll-yaw limit cycle there is "
        f"psi {listed(o, shown, 'psi_amp_deg')} deg at {' / '.join(_kt(v) for v in shown)} kt "
        f"(largest {_amp(o[peak_kt]['psi_amp_deg'])} deg at {_kt(peak_kt)} kt"
        + (f"; {max(o[v]['psi_amp_deg'] for v in quiet):.2f} deg or less at {_kt(quiet[0])}-{_kt(quiet[-1])} kt"
           if quiet else "")
        + f"; half peak-to-peak over the last third of each {doc['meta']['duration_s']:g} s flight).",
        f"The ACH removes it: psi <= {a_max:.4f} deg at {_kt(lo)}-{_kt(hi)} kt"
        + (f", {listed(a, beyond_a, 'psi_amp_deg', lambda x: f'{x:.4f}')} deg at "
           f"{' / '.join(_kt(v) for v in beyond_a)} kt" if beyond_a else "") + ".",
        f"The ACH with the cable-length controller leaves psi <= {_amp(b_max)} deg at {_kt(lo)}-{_kt(hi)} kt "
        f"(largest at {_kt(b_at)} kt)"
        + (f" and holds {' / '.join(_kt(v) for v in beyond_b)} kt (psi {listed(b, beyond_b, 'psi_amp_deg')} deg, "
           f"hook {listed(b, beyond_b, 'hook_max_ft')} ft)" if beyond_b else "") + ".",
        f"First rear-cable slack: {slack_text(OPEN)} open loop, {slack_text(ACH)} with the ACH, {slack_text(BOTH)} "
        f"with both.",
    ]
    if region:
        fr = [r["rear_slack_fraction"] for r in region]
        parts.append(
            f"At and above each mode's slack speed the rear cables are slack {100 * min(fr):.0f}-{100 * max(fr):.0f} % "
            f"of the window"
            + (f"; the controlled modes' hook sits at {min(r['hook_max_ft'] for r in controlled):.2f}-"
               f"{max(r['hook_max_ft'] for r in controlled):.2f} ft of its {travel:g} ft travel" if controlled else "")
            + ".")
    tumbled = _tumbled(doc)
    if tumbled:
        parts.append("The load tumbles (yaws past 90 deg from the aircraft's heading, where the sling's cables would "
                     "cross; no amplitude is read) at " + "; ".join(f"{_speeds(tumbled[m])} kt {m}" for m in
                                                                    (OPEN, ACH, BOTH) if m in tumbled) + ".")
    return " ".join(parts)


def sweep_table(doc: dict) -> str:
    """docs/host.md's table of the default sweep: per speed psi amplitude, rear slack fraction and the ACH's
    largest hook displacement, per mode."""
    rows = _rows(doc)
    speeds = sorted({v for m in rows.values() for v in m})
    lines = ["| kt | psi open loop | psi ACH | psi ACH + CL | slack open loop | slack ACH | slack ACH + CL | hook ACH | "
             "hook ACH + CL |", "|---|---|---|---|---|---|---|---|---|"]

    tumbling = {(m, v) for m, vs in _tumbled(doc).items() for v in vs}

    def cell(m, v, key, fmt):
        r = rows.get(m, {}).get(v)
        return fmt(r[key]) if r is not None else "-" if (m, v) in tumbling else "failed"

    def psi(m, v):
        return "tumble" if (m, v) in tumbling else cell(m, v, "psi_amp_deg", _amp)

    for v in speeds:
        lines.append("| " + " | ".join([_kt(v)] + [psi(m, v) for m in (OPEN, ACH, BOTH)]
                                       + [cell(m, v, "rear_slack_fraction", lambda x: f"{x:.2f}")
                                          for m in (OPEN, ACH, BOTH)]
                                       + [cell(m, v, "hook_max_ft", lambda x: f"{x:.2f}") for m in (ACH, BOTH)])
                     + " |")
    return "\n".join(lines)


def _when(t: dict, with_date: bool = True) -> str:
    load = t["load_average"]
    note = f"; {t['note']}" if t.get("note") else ""
    date = f"{t['date']}, commit {t['commit']}, " if with_date else ""
    return f"{date}load average {load[0]:.1f} before, {load[1]:.1f} after{note}"


def _duration(s: float) -> str:
    return f"{s:.1f} s" if s < 60 else f"{int(s // 60)} min {s % 60:.0f} s"


def _timing(t: dict, with_date: bool = True) -> str:
    return f"{_duration(t['wall_s'])} wall, {_duration(t['cpu_s'])} CPU ({_when(t, with_date)})"


def _is_sweep(t: dict) -> bool:
    return t["command"] == "conex-jsb sweep"


def timings_text(timings: dict) -> str:
    """One measured time per tour command: wall and CPU time, with the machine and the load."""
    m = timings["machine"]
    tour = [t for t in timings["commands"] if not _is_sweep(t)]
    when = {(t["date"], t["commit"]) for t in tour}
    common = f" on {tour[0]['date']} (commit {tour[0]['commit']})" if len(when) == 1 else ""
    lines = [f"Times, measured by `bench/bench_tour.py`{common} on {m['cpu']} ({m['cores']} cores shared with other "
             f"work, {m['python']}), each command once as the tour gives it: wall time, the process's CPU time "
             "(the steadier number on a shared machine), and the 1-minute load average before and after:", ""]
    lines += [f"* `{t['command']}`: {_timing(t, with_date=not common)}" for t in tour]
    return "\n".join(lines)


def sweep_timing_text(timings: dict) -> str:
    t = next(t for t in timings["commands"] if _is_sweep(t))
    m = timings["machine"]
    return f"{_timing(t)}, on {m['cpu']} ({m['cores']} cores shared with other work)."


def blocks(root: Path) -> dict[str, str]:
    """Each generated block's name -> its text, from the committed result files under ``root``."""
    doc = json.loads((root / SWEEP_FILE).read_text())
    timings = json.loads((root / TIMINGS_FILE).read_text())
    return {"default sweep result": sweep_paragraph(doc), "default sweep table": sweep_table(doc),
            "tour timings": timings_text(timings), "default sweep timing": sweep_timing_text(timings)}


# which file holds which blocks
FILES = {Path("README.md"): ("default sweep timing", "default sweep result", "tour timings"),
         Path("docs/host.md"): ("default sweep table", "default sweep result")}


def replace_blocks(text: str, generated: dict[str, str], names) -> str:
    """``text`` with each named block's markers filled by its generated text; a missing marker is a ValueError."""
    for name in names:
        begin, end = _markers(name)
        if text.count(begin) != 1 or text.count(end) != 1:
            raise ValueError(f"the markers of block '{name}' must each appear once: {begin} ... {end}")
        head, rest = text.split(begin, 1)
        tail = rest.split(end, 1)[1]
        text = head + begin + "\n" + generated[name] + "\n" + end + tail
    return text


def rendered(root: Path) -> dict[Path, str]:
    """Each file with generated blocks -> its text with the blocks rendered from the committed results."""
    generated = blocks(root)
    return {p: replace_blocks((root / p).read_text(), generated, names) for p, names in FILES.items()}


# ------------------------------------------------------------------------------------------------- the tour
TOUR_BEGIN, TOUR_END = "<!-- tour: begin -->", "<!-- tour: end -->"
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")


@dataclass(frozen=True)
class TourStep:
    """One command of the README's tour and the lines it prints (excerpts: each must be a substring of one line
    of its output, its numbers within one unit of their last printed digit)."""

    argv: tuple[str, ...]
    prints: tuple[str, ...]

    def matches(self, output: str) -> str | None:
        """None if every expected line is in ``output``; else the first line that is not."""
        lines = output.splitlines()
        for want in self.prints:
            if not any(_line_matches(want, got) for got in lines):
                return want
        return None


def _line_matches(want: str, got: str) -> bool:
    """``want`` is in ``got`` with any run of spaces for a space and its numbers within one unit of their last
    printed digit."""
    numbers = _NUMBER.findall(want)
    texts = _NUMBER.split(want)
    regex = "".join(r"\s+".join(map(re.escape, re.split(r"\s+", t))) + (f"({_NUMBER.pattern})" if i < len(numbers) else "")
                    for i, t in enumerate(texts))
    return any(all(within_last_digit(expected, float(found)) for expected, found in zip(numbers, m.groups()))
               for m in re.finditer(regex, got))


def within_last_digit(quoted: str, value: float) -> bool:
    """``value`` agrees with the printed number ``quoted`` to within one unit of its last digit."""
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    return abs(float(quoted) - value) <= 1.0001 * 10.0 ** -decimals


def parse_tour(readme: str) -> list[TourStep]:
    """The tour between its markers: a ``$ conex-jsb ...`` line is a command, the lines under it (up to the
    next command) what it prints."""
    if TOUR_BEGIN not in readme or TOUR_END not in readme:
        raise ValueError(f"the README has no tour between {TOUR_BEGIN} and {TOUR_END}")
    body = readme.split(TOUR_BEGIN, 1)[1].split(TOUR_END, 1)[0]
    steps: list[list] = []
    for line in body.splitlines():
        if line.startswith("$ "):
            steps.append([tuple(shlex.split(line[2:])), []])
        elif steps and line.strip() and not line.startswith("```"):
            steps[-1][1].append(line.strip())
    return [TourStep(argv, tuple(prints)) for argv, prints in steps]


def main(argv: list[str] | None = None) -> int:
    root = Path(argv[0]) if argv else Path.cwd()
    for path, text in rendered(root).items():
        (root / path).write_text(text)
        print(f"wrote {root / path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
