"""The conex MAVLink dialect: ids clear of pymavlink's bundled dialects, and
the committed generated module matches mavgen's output for the XML."""
import json
import re
from pathlib import Path

import pymavlink
import pytest

from conex_jsb.telemetry.mavlink import conex_dialect, generate


def test_message_ids_clear_of_every_bundled_dialect():
    ours = {int(i) for i in re.findall(r'<message id="(\d+)"', generate.XML_PATH.read_text())}
    assert ours, "the dialect declares no message"
    bundled = {}
    for xml in Path(pymavlink.__file__).parent.joinpath("dialects").rglob("*.xml"):
        if xml.resolve() == generate.XML_PATH.resolve():
            continue
        for i in re.findall(r'<message id="(\d+)"', xml.read_text(errors="replace")):
            bundled.setdefault(int(i), xml.name)
    clash = {i: bundled[i] for i in ours if i in bundled}
    assert not clash, f"conex message ids also used by {clash}"
    assert all(i > 255 for i in ours), "MAVLink 2 only: ids above 255"


def test_includes_common_and_generated_module_has_both():
    assert "<include>common.xml</include>" in generate.XML_PATH.read_text()
    for name in ("CONEX_LOAD_STATE", "CONEX_HOOK_FORCES", "CONEX_CABLE_TENSIONS", "CONEX_CONTROLLERS",
                 "HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "NAMED_VALUE_FLOAT"):
        assert hasattr(conex_dialect, f"MAVLink_{name.lower()}_message"), name


def test_stamp_matches_xml():
    stamp = json.loads(generate.STAMP_PATH.read_text())
    assert stamp["xml_sha256"] == generate.xml_sha256(), (
        "conex.xml changed since conex_dialect.py was generated: run "
        "python -m conex_jsb.telemetry.mavlink.generate")


def _conex_classes(text: str) -> str:
    """The generated code of the conex messages alone (unaffected by upstream common.xml)."""
    blocks = re.findall(r"(class MAVLink_conex_\w+_message\(MAVLink_message\):.*?)(?=\nclass |\Z)", text, re.S)
    ids = re.findall(r"MAVLINK_MSG_ID_CONEX_\w+ = \d+", text)
    return "\n".join(ids + blocks)


def test_generated_module_matches_mavgen_output(tmp_path):
    fresh = generate.generate(tmp_path / "conex_dialect.py")
    committed = generate.MODULE_PATH.read_text()
    stamp = json.loads(generate.STAMP_PATH.read_text())
    from importlib.metadata import version

    assert _conex_classes(fresh), "no conex message classes in mavgen's output"
    assert _conex_classes(fresh) == _conex_classes(committed), (
        "conex_dialect.py differs from mavgen's output of conex.xml: regenerate it")
    if version("pymavlink") == stamp["pymavlink_version"]:
        assert fresh == committed, "conex_dialect.py differs from mavgen's output: regenerate it"


def test_a_changed_xml_is_caught(tmp_path):
    """The comparison is able to fail: an edited field changes the generated code."""
    xml = tmp_path / "conex.xml"
    xml.write_text(generate.XML_PATH.read_text().replace('name="tau_rear_g"', 'name="tau_aft_g"'))
    changed = generate.generate(tmp_path / "out.py", xml)
    assert _conex_classes(changed) != _conex_classes(generate.MODULE_PATH.read_text())


def test_the_committed_controllers_message_is_the_registrys():
    """CONEX_CONTROLLERS is written from the controller registry: the committed XML is what the generator
    writes, field for field the telemetry's controller signals."""
    from conex_jsb.control.signals import TELEMETRY_SIGNALS

    text = generate.XML_PATH.read_text()
    assert generate.with_controllers(text) == text, (
        "conex.xml's CONEX_CONTROLLERS differs from the controller registry: run "
        "python -m conex_jsb.telemetry.mavlink.generate")
    assert tuple(conex_dialect.MAVLink_conex_controllers_message.fieldnames[1:]) == TELEMETRY_SIGNALS


def test_a_registry_change_is_caught():
    """The comparison is able to fail: a controller less changes the generated message."""
    from conex_jsb.control.registry import CONTROLLERS

    text = generate.XML_PATH.read_text()
    fewer = generate.with_controllers(text, CONTROLLERS[:-1])
    assert fewer != text and f'name="{CONTROLLERS[-1].on.name}"' not in fewer


def test_the_telemetry_docs_name_every_field_of_the_conex_messages():
    """docs/telemetry.md's table of the conex messages names each message's every field (a controller added to
    the registry adds its command and flag to CONEX_CONTROLLERS: the table must say so)."""
    doc = (Path(__file__).resolve().parents[2] / "docs" / "telemetry.md").read_text()
    rows = {m[1]: (int(m[0]), m[2]) for m in re.findall(r"^\| (\d+) \| (CONEX_\w+) \| (.*) \|$", doc, re.M)}
    ours = set(re.findall(r'<message id="\d+" name="(\w+)"', generate.XML_PATH.read_text()))
    assert set(rows) == ours, f"docs/telemetry.md's table lists {sorted(rows)}, the dialect {sorted(ours)}"
    for name, (msg_id, text) in rows.items():
        msg = getattr(conex_dialect, f"MAVLink_{name.lower()}_message")
        assert msg_id == msg.id, f"{name}: docs say id {msg_id}, the dialect {msg.id}"
        named = set(" ".join(re.findall(r"`([^`]+)`", text)).split())
        for prefix, lo, unit, hi in re.findall(r"(\w+?)(\d+)_(\w+) \.\. \w+?(\d+)_\w+", text):
            named |= {f"{prefix}{i}_{unit}" for i in range(int(lo), int(hi) + 1)}
        missing = [f for f in msg.fieldnames if f != "time_boot_ms" and f not in named]
        assert not missing, f"docs/telemetry.md's {name} row does not name {missing}"
