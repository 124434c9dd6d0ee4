"""Unit conversions happen only in conex_jsb/units.py: the package's other modules call its named functions
and constants. The scan (ast) flags math/numpy's degrees, radians, deg2rad, rad2deg (called or not), a
multiplication or division by 12 (inches and feet), a product or quotient of 180 and pi, and the literal
factors of knots, metres, nautical miles and newtons, also rounded to five digits (1.6878, 57.296). A failure
lists every hit as file:line."""

import ast
import math
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "conex_jsb"
GENERATED = {"telemetry/mavlink/conex_dialect.py"}          # pymavlink's generated dialect (text, not code)

CONVERTERS = {"degrees", "radians", "deg2rad", "rad2deg"}
MODULES = {"math", "np", "numpy"}
# kt -> ft/s, ft/s -> kt, kt -> m/s, ft -> m, m -> ft, deg/rad, rad/deg, lbf -> N, N -> lbf, nmi in m, nmi in ft
FACTORS = (1852.0 / 0.3048 / 3600.0, 0.3048 * 3600.0 / 1852.0, 1852.0 / 3600.0, 0.3048, 1.0 / 0.3048,
           180.0 / math.pi, math.pi / 180.0, 4.4482216152605, 0.224808943099710, 1852.0, 1852.0 / 0.3048)


def _is_number(node, value: float) -> bool:
    return (isinstance(node, ast.Constant) and isinstance(node.value, (int, float))
            and not isinstance(node.value, bool) and node.value == value)


def _is_pi(node) -> bool:
    return isinstance(node, ast.Attribute) and node.attr == "pi"


def _second_moment(node) -> bool:
    """``m (a^2 + b^2) / 12``: a uniform box's moment of inertia, a shape factor rather than inches."""
    return (isinstance(node.op, ast.Div) and _is_number(node.right, 12)
            and any(isinstance(n, ast.BinOp) and isinstance(n.op, ast.Pow) and _is_number(n.right, 2)
                    for n in ast.walk(node.left)))


def conversions(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every unit conversion written out in a module's syntax tree."""
    hits = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr in CONVERTERS and isinstance(node.value, ast.Name)
                and node.value.id in MODULES):
            hits.append((node.lineno, f"{node.value.id}.{node.attr}"))
        elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
            if ((_is_number(node.left, 12) or _is_number(node.right, 12))
                    and not _second_moment(node)):
                hits.append((node.lineno, "a factor 12 (inches/feet)"))
            inside = list(ast.walk(node))
            if (any(_is_number(n, 180) for n in inside) and any(map(_is_pi, inside))
                    and any(_is_number(n, 180) or _is_pi(n) for n in (node.left, node.right))):
                hits.append((node.lineno, "180 and pi (degrees/radians)"))
        elif (isinstance(node, ast.Constant) and isinstance(node.value, float)
              and any(math.isclose(node.value, f, rel_tol=1e-4) for f in FACTORS)):
            hits.append((node.lineno, f"the factor {node.value!r}"))
    return sorted(set(hits))


def _scan() -> dict[str, list[tuple[int, str]]]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "units.py" or rel in GENERATED:
            continue
        hits = conversions(ast.parse(path.read_text(encoding="utf-8")))
        if hits:
            out[rel] = hits
    return out


def test_unit_conversions_only_in_units_py():
    found = _scan()
    assert not found, "unit conversions outside conex_jsb/units.py (use its functions and constants):\n" + "\n".join(
        f"  {f}:{line}: {what}" for f, hits in found.items() for line, what in hits)


def test_the_scan_sees_each_kind_of_conversion():
    src = """
a = math.degrees(x)
b = np.radians(y)
f = math.degrees
c = d_in / 12.0
d = 12 * d_ft
e = beta * 180.0 / math.pi
g = math.pi / 180.0
h = v * 1.6878098571011957
k = x_m / 0.3048
m = v * 1.6878
n = v * 3600.0 / 6076.11549
ok = 2.0 * math.pi * f_hz / 12.5 + 360.0 % 180.0
box = m * (a ** 2 + b ** 2) / 12.0
"""
    lines = {line for line, _ in conversions(ast.parse(src))}
    assert lines == set(range(2, 13)), sorted(lines)
