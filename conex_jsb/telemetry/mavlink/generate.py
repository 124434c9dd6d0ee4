"""Generate the conex MAVLink dialect: its CONEX_CONTROLLERS message from the controller registry, and its
Python module with pymavlink's mavgen.

``conex.xml``'s CONEX_CONTROLLERS message is written from control/registry.py (each controller's command, then
each one's on flag: control/signals.py TELEMETRY_SIGNALS), the rest of the XML by hand. The generated module
``conex_dialect.py`` is committed beside ``conex.xml``; a stamp file records the SHA-256 of the XML and the
pymavlink version whose ``common.xml`` went into it. ``tests/telemetry/test_dialect.py`` fails when the XML's
controllers differ from the registry's or the committed module from mavgen's output. Rewrite all three with
``python -m conex_jsb.telemetry.mavlink.generate``.
"""
from __future__ import annotations

import hashlib
import json
import re
import shutil
import sys
import tempfile
from importlib.metadata import version
from pathlib import Path
from xml.sax.saxutils import escape

from ...control.registry import CONTROLLERS

HERE = Path(__file__).resolve().parent
XML_PATH = HERE / "conex.xml"
MODULE_PATH = HERE / "conex_dialect.py"
STAMP_PATH = HERE / "conex_dialect.stamp.json"


CONTROLLERS_MESSAGE = re.compile(r'    <message id="43103" name="CONEX_CONTROLLERS">.*?</message>\n', re.S)


def controllers_message(specs=CONTROLLERS) -> str:
    """The CONEX_CONTROLLERS message of the controllers ``specs`` (sim/stages.py ControllerSpec): each one's
    command (float), then each one's on flag (uint8_t), in their order."""
    titles = [s.title for s in specs]
    who = titles[0] if len(titles) == 1 else ", ".join(titles[:-1]) + " and " + titles[-1]
    fields = [("uint32_t", "time_boot_ms", ' units="ms"', "Simulation time since the run started.")]
    fields += [("float", s.command.name, "", s.command.description) for s in specs]
    fields += [("uint8_t", s.on.name, "", s.on.description) for s in specs]
    lines = ['    <message id="43103" name="CONEX_CONTROLLERS">',
             f"      <description>State of the {escape(who)}.</description>"]
    lines += [f'      <field type="{t}" name="{n}"{u}>{escape(d)}</field>' for t, n, u, d in fields]
    return "\n".join(lines + ["    </message>"]) + "\n"


def with_controllers(xml_text: str, specs=CONTROLLERS) -> str:
    """``xml_text`` (conex.xml) with its CONEX_CONTROLLERS message written from ``specs``."""
    if not CONTROLLERS_MESSAGE.search(xml_text):
        raise ValueError("the dialect has no CONEX_CONTROLLERS message (id 43103) to write the controllers into")
    return CONTROLLERS_MESSAGE.sub(lambda _: controllers_message(specs), xml_text, count=1)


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
    """Rewrite the XML's controllers, the module and its stamp (``test_dialect`` checks them against the
    registry and mavgen's output)."""
    XML_PATH.write_text(with_controllers(XML_PATH.read_text()))
    generate(MODULE_PATH)
    STAMP_PATH.write_text(json.dumps({"xml_sha256": xml_sha256(), "pymavlink_version": version("pymavlink")},
                                     indent=2) + "\n")
    print(f"wrote {MODULE_PATH} and {STAMP_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
