"""One schema mechanism for every settings file: the presets and ``--config`` files (conex_jsb/config.py),
the controllers' and the telemetry's sections of them (control/settings.py and each controller module, telemetry/settings.py) and the
study files (study/spec.py).

A :class:`Field` says what a key holds (its kind, range or choices, default); :func:`check` returns the
value normalised or raises :class:`~conex_jsb.errors.ConfigError` in one format::

    <source>: key '<dotted>' = <value> <what is wrong>; allowed: <range or choices>
    <source>: key '<dotted>' = <value> is unknown; did you mean '<nearest>'? allowed in [<section>]: ...

TOML is read with tomllib and written with tomli-w. Nothing here does I/O at import.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .errors import ConfigError

INF = math.inf


@dataclass(frozen=True)
class Range:
    """The allowed range of a number: ``[lo, hi]``, either end open when its flag says so."""

    lo: float = -INF
    hi: float = INF
    lo_inclusive: bool = True
    hi_inclusive: bool = True

    def __contains__(self, v: float) -> bool:
        return ((v >= self.lo if self.lo_inclusive else v > self.lo)
                and (v <= self.hi if self.hi_inclusive else v < self.hi))

    def __str__(self) -> str:
        return (f"{'[' if self.lo_inclusive and self.lo > -INF else '('}{self.lo:g}, {self.hi:g}"
                f"{']' if self.hi_inclusive and self.hi < INF else ')'}")


ANY = Range()
POSITIVE = Range(0.0, INF, lo_inclusive=False)
NONNEGATIVE = Range(0.0, INF)
# The airspeed envelopes, kt, every command line and file checks against (one place each):
# the load model alone (tunnel, linear model, static slack scan): the paper analyses it over 0-200 kt (Fig. 15);
# 250 kt is the top of analysis.trim's slack scan.
LOAD_AIRSPEED_KT = Range(0.0, 250.0)
# the CH-47 host with the load (fly, sweep, flight studies, design on the coupled model): measured, the host trims
# with the default load at 150 kt (residual 6e-9 g) and does not at 160 kt (TrimError, residual 0.023 g).
FLIGHT_AIRSPEED_KT = Range(0.0, 150.0)
# the bare CH-47 host (host.trim, the hook forces given, no load model): measured, it trims at 190 kt and does not
# at 195 kt (TrimError, residual 0.0028 g)
HOST_AIRSPEED_KT = Range(0.0, 190.0)


@dataclass(frozen=True)
class Field:
    """What one key holds. ``kind``: ``number``, ``int``, ``str``, ``bool``, ``list`` (of ``item``, ``length``
    elements when given, at least ``min_length``, ``order`` ``increasing`` (strictly) or ``nondecreasing``),
    ``table`` (any mapping) or ``names`` (a list of strings). ``choices`` restricts a string; ``range`` a number;
    ``note`` says why (appended to what is allowed)."""

    kind: str
    default: Any = None
    range: Range = ANY
    choices: tuple = ()
    required: bool = False
    item: "Field | None" = None
    length: int | None = None
    min_length: int = 0
    order: str = ""
    note: str = ""

    def allowed(self) -> str:
        return self._allowed() + (f" ({self.note})" if self.note else "")

    def _allowed(self) -> str:
        if self.choices:
            return ", ".join(map(str, self.choices))
        if self.kind in ("number", "int"):
            return ("integers in " if self.kind == "int" else "") + str(self.range)
        if self.kind == "bool":
            return "true, false"
        if self.kind == "list" and self.item is not None:
            n = f"{self.length} " if self.length else f"at least {self.min_length} " if self.min_length else ""
            order = {"increasing": ", strictly increasing", "nondecreasing": ", non-decreasing"}.get(self.order, "")
            return f"a list of {n}{self.item.kind}s, each {self.item.allowed()}{order}"
        return {"str": "a string", "table": "a table", "names": "a list of names", "list": "a list"}.get(
            self.kind, self.kind)


LOAD_AIRSPEED = Field("number", range=LOAD_AIRSPEED_KT, note="kt, the load model's range")
FLIGHT_AIRSPEED = Field("number", range=FLIGHT_AIRSPEED_KT, note="kt, the host's trim envelope with the load")
HOST_AIRSPEED = Field("number", range=HOST_AIRSPEED_KT, note="kt, the bare host's trim envelope")
# run lengths, s (choices): a coupled flight up to an hour of flight time (fly, sweep, ramps); a tunnel run any
# length short of 1e6 s; neither zero (a run records at least one step: sim.run refuses duration_s = 0)
FLIGHT_DURATION = Field("number", range=Range(0.0, 3600.0, lo_inclusive=False), note="s")
TUNNEL_DURATION = Field("number", range=Range(0.0, 1e6, lo_inclusive=False, hi_inclusive=False), note="s")


def error(dotted: str, value: Any, problem: str, allowed: str | None = None, source: str = "",
          cls: type[ConfigError] = ConfigError) -> ConfigError:
    """The one error format: the key, the value, what is wrong, what is allowed."""
    text = f"key '{dotted}' = {value!r} {problem}" + (f"; allowed: {allowed}" if allowed else "")
    return cls(f"{source}: {text}" if source else text)


def missing(dotted: str, field: Field, source: str = "", cls: type[ConfigError] = ConfigError) -> ConfigError:
    text = f"key '{dotted}' is missing; allowed: {field.allowed()}"
    return cls(f"{source}: {text}" if source else text)


def unknown(dotted: str, value: Any, known: Iterable[str], source: str = "",
            cls: type[ConfigError] = ConfigError) -> ConfigError:
    """An unknown key: the nearest known keys of its section (did you mean), a key that lacks its unit
    suffix, or the known sections when its section is unknown. ``known``: every known dotted key."""
    known = list(dict.fromkeys(known))
    section, _, key = dotted.rpartition(".")
    siblings = [k.rpartition(".")[2] for k in known if k.rpartition(".")[0] == section]
    pre = f"{source}: " if source else ""
    with_unit = [s for s in siblings if s.startswith(key + "_")]
    if with_unit and key:
        return cls(f"{pre}key '{dotted}' = {value!r} has no unit; the key carries its unit in its name: "
                   f"did you mean '{_join(section, with_unit[0])}'?")
    if section and not siblings and not any(k.startswith(section + ".") for k in known):
        sections = sorted({k.rpartition(".")[0] for k in known} - {""})
        close = difflib.get_close_matches(section, sections, n=1)
        hint = f" did you mean '[{close[0]}]'?" if close else ""
        return cls(f"{pre}section '[{section}]' (key '{dotted}' = {value!r}) is unknown;{hint} "
                   f"allowed sections: {', '.join(sections)}")
    close = difflib.get_close_matches(key, siblings, n=3)
    text = f"{pre}key '{dotted}' = {value!r} is unknown"
    if close:
        text += f" (did you mean {', '.join(repr(_join(section, c)) for c in close)}?)"
    return cls(text + f"; allowed in {f'[{section}]' if section else 'the file'}: {', '.join(siblings)}")


def _join(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def check(dotted: str, value: Any, field: Field, source: str = "", cls: type[ConfigError] = ConfigError) -> Any:
    """``value`` checked against ``field`` and normalised (numbers to float, integers to int)."""
    def bad(problem: str) -> ConfigError:
        return error(dotted, value, problem, field.allowed(), source, cls)

    kind = field.kind
    if kind == "table":
        if not isinstance(value, Mapping):
            raise bad("must be a table")
        return dict(value)
    if kind == "names":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise bad("must be a list of names")
        for v in value:
            if field.choices and v not in field.choices:
                raise error(dotted, value, f"holds {v!r}, which is not allowed", field.allowed(), source, cls)
        return list(value)
    if kind == "list":
        if not isinstance(value, list):
            raise bad("must be a list")
        if field.length is not None and len(value) != field.length:
            raise bad(f"must have {field.length} elements")
        if len(value) < field.min_length:
            raise bad(f"must have at least {field.min_length} elements")
        item = field.item or Field("number")
        out = [check(f"{dotted}[{i}]", v, item, source, cls) for i, v in enumerate(value)]
        for i in range(1, len(out)) if field.order else ():
            if out[i] < out[i - 1] or (out[i] == out[i - 1] and field.order == "increasing"):
                raise error(f"{dotted}[{i}]", value[i], f"must be {'above' if field.order == 'increasing' else 'at least'}"
                            f" the previous element {value[i - 1]!r}", field.allowed(), source, cls)
        return out
    if kind == "str":
        if not isinstance(value, str):
            raise bad("must be a string")
        if field.choices and value not in field.choices:
            raise bad("is not allowed")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad("must be true or false")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad("must be a number")
    if kind == "int" and not (isinstance(value, int) or float(value).is_integer()):
        raise bad("must be an integer")
    v = float(value)
    if not math.isfinite(v):
        raise bad("must be a finite number")
    if v not in field.range:
        raise bad("is out of range")
    return int(v) if kind == "int" else v


@dataclass(frozen=True)
class Rule:
    """A rule across keys: ``value`` of the keys' values, named ``name`` in the error (e.g. ``'aero.s_ref_ft2 *
    aero.l_ref_ft'``), checked against ``field`` like any key."""

    name: str
    keys: tuple[str, ...]
    value: Callable[..., Any]
    field: Field


def check_rules(flat: Mapping[str, Any], rules: Iterable[Rule], source: str = "",
                cls: type[ConfigError] = ConfigError) -> None:
    """Each rule on ``flat`` (dotted key -> value), in order; the first that fails raises in the one format."""
    for r in rules:
        check(r.name, r.value(*(flat[k] for k in r.keys)), r.field, source, cls)


def check_table(where: str, table: Any, fields: Mapping[str, Field], source: str = "",
                cls: type[ConfigError] = ConfigError, defaults: bool = True) -> dict[str, Any]:
    """Every key of ``table`` (the section ``[where]``) checked against ``fields``; an unknown key is an error;
    with ``defaults`` the missing ones take their field's default (or are an error when ``required``)."""
    if not isinstance(table, Mapping):
        raise error(where, table, "must be a table", f"a table of {', '.join(fields)}", source, cls)
    known = [_join(where, k) for k in fields]
    out = {}
    for key, value in table.items():
        if key not in fields:
            raise unknown(_join(where, key), value, known, source, cls)
        out[key] = check(_join(where, key), value, fields[key], source, cls)
    if defaults:
        for key, f in fields.items():
            if key not in out:
                if f.required:
                    raise missing(_join(where, key), f, source, cls)
                out[key] = f.default.copy() if isinstance(f.default, (dict, list)) else f.default
    return out


def flatten(tree: Mapping[str, Any], prefix: str = "", leaf=lambda v: False) -> dict[str, Any]:
    """A nested tree as dotted keys; ``leaf(v)`` marks a mapping that is a value (a study's distribution)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and not leaf(value):
            out.update(flatten(value, dotted + ".", leaf))
        else:
            out[dotted] = value
    return out


def read_toml(path: str | Path, what: str = "config file", cls: type[ConfigError] = ConfigError,
              text: str | None = None) -> dict[str, Any]:
    """A TOML file parsed (or ``text``, its contents, which ``path`` then only names); a missing file or a syntax
    error is one line naming the file (and the line)."""
    path = Path(path)
    try:
        if text is not None:
            return tomllib.loads(text)
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise cls(f"{what} '{path}' does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise cls(f"{what} '{path}': {err}") from None


def _plain(v: Any) -> Any:
    """numpy arrays and scalars, tuples as the TOML types tomli-w writes."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "tolist"):                     # numpy array or scalar
        return _plain(v.tolist())
    return v


def to_toml(tree: Mapping[str, Any]) -> str:
    """A configuration tree (or a run's sidecar) as TOML text, written by tomli-w."""
    import tomli_w
    return tomli_w.dumps(_plain(tree))
