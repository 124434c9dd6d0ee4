"""Generate the Python module of the conex MAVLink dialect with pymavlink's mavgen.

The generated module ``conex_dialect.py`` is committed beside ``conex.xml``; a stamp file records the
SHA-256 of the XML and the pymavlink version whose ``common.xml`` went into it.
``tests/telemetry/test_dialect.py`` regenerates it and fails when the XML and the committed module differ.
Rewrite both with ``python -m conex_jsb.telemetry.mavlink.generate``.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
from importlib.metadata import version
from pathlib import Path

HERE = Path(__file__).resolve().parent
XML_PATH = HERE / "conex.xml"
MODULE_PATH = HERE / "conex_dialect.py"
STAMP_PATH = HERE / "conex_dialect.stamp.json"


def xml_sha256(path: Path = XML_PATH) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def generate(output: Path, xml: Path = XML_PATH) -> str:
    """Run mavgen on ``xml`` and write the Python 3 MAVLink 2 module to ``output``; returns its text.
    mavgen resolves ``<include>`` beside the including file: the XML goes into a copy of the MAVLink 2
    definitions pymavlink ships."""
    import pymavlink
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory(prefix="conex-mavgen-") as tmp:
        defs = Path(tmp) / "v20"
        shutil.copytree(Path(pymavlink.__file__).resolve().parent / "dialects" / "v20", defs,
                        ignore=shutil.ignore_patterns("*.py", "*.pyc", "__pycache__"))
        shutil.copy(xml, defs / xml.name)
        out = Path(tmp) / "conex_dialect.py"
        if not mavgen.mavgen(mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=True),
                             [str(defs / xml.name)]):
            raise RuntimeError(f"mavgen rejected {xml}")
        text = out.read_text()
    output.write_text(text)
    return text


def main() -> int:
    """Rewrite the module and its stamp (``test_dialect`` checks them against mavgen's output)."""
    generate(MODULE_PATH)
    STAMP_PATH.write_text(json.dumps({"xml_sha256": xml_sha256(), "pymavlink_version": version("pymavlink")},
                                     indent=2) + "\n")
    print(f"wrote {MODULE_PATH} and {STAMP_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
