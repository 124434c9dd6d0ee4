"""Generate the Python module of the conex MAVLink dialect with pymavlink's mavgen.

The generated module ``conex_dialect.py`` is committed beside ``conex.xml``; a
stamp file records the SHA-256 of the XML and the pymavlink version whose
``common.xml`` went into it. ``tests/telemetry/test_dialect.py`` regenerates it
and fails when the XML and the committed module differ.

    python -m conex_jsb.telemetry.mavlink.generate          # rewrite the module
    python -m conex_jsb.telemetry.mavlink.generate --check  # exit 1 if out of date
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import sys
import tempfile
from importlib.metadata import version
from pathlib import Path

HERE = Path(__file__).resolve().parent
XML_PATH = HERE / "conex.xml"
MODULE_PATH = HERE / "conex_dialect.py"
STAMP_PATH = HERE / "conex_dialect.stamp.json"


def pymavlink_xml_dir() -> Path:
    """Folder of the MAVLink 2 dialect XML files that pymavlink ships."""
    import pymavlink

    return Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"


def _includes(xml_text: str) -> list[str]:
    return re.findall(r"<include>\s*([^<\s]+)\s*</include>", xml_text)


def xml_sha256(path: Path = XML_PATH) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def generate(output: Path, xml: Path = XML_PATH) -> str:
    """Run mavgen on ``xml`` (its includes resolved from pymavlink's bundled
    definitions) and write the Python 3 MAVLink 2 module to ``output``.
    Returns the module's text."""
    from pymavlink.generator import mavgen

    src = pymavlink_xml_dir()
    with tempfile.TemporaryDirectory(prefix="conex-mavgen-") as tmp:
        tmpdir = Path(tmp)
        # mavgen resolves <include> relative to the including file: lay the
        # dialect and (transitively) everything it includes side by side.
        pending = [xml.name]
        shutil.copy(xml, tmpdir / xml.name)
        seen = set()
        while pending:
            name = pending.pop()
            if name in seen:
                continue
            seen.add(name)
            path = tmpdir / name
            if not path.exists():
                found = src / name
                if not found.exists():
                    raise FileNotFoundError(
                        f"{xml.name} includes {name}, which pymavlink does not ship in {src}")
                shutil.copy(found, path)
            pending.extend(_includes(path.read_text()))
        out = tmpdir / "conex_dialect.py"
        opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=True)
        if not mavgen.mavgen(opts, [str(tmpdir / xml.name)]):
            raise RuntimeError(f"mavgen rejected {xml}")
        text = out.read_text()
    output.write_text(text)
    return text


def stamp() -> dict:
    return {"xml_sha256": xml_sha256(), "pymavlink_version": version("pymavlink")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check; exit 1 when out of date")
    args = ap.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = generate(Path(tmp) / "conex_dialect.py")
        same = MODULE_PATH.exists() and MODULE_PATH.read_text() == fresh
        print("up to date" if same else f"{MODULE_PATH} differs from mavgen's output of {XML_PATH}")
        return 0 if same else 1
    generate(MODULE_PATH)
    STAMP_PATH.write_text(json.dumps(stamp(), indent=2) + "\n")
    print(f"wrote {MODULE_PATH} and {STAMP_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
