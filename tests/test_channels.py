"""The channel registry (conex_jsb/channels.py) is the one list of recorded quantities: the run file's, the
telemetry's, the MAVLink dialect's load messages and the sensor effects' come from it, and the load model's
output vector holds every load channel."""
import re
import xml.etree.ElementTree as ET

from conex_jsb import channels
from conex_jsb.effects import SENSOR_QUANTITIES
from conex_jsb.load.model import OUTPUT_NAMES
from conex_jsb.runfile import AIRCRAFT_QUANTITIES, QUANTITIES
from conex_jsb.telemetry.mavlink import generate
from conex_jsb.telemetry.sink import LOAD_COLUMNS
from conex_jsb.units import unit_kind

NOT_CHANNELS = {"time_boot_ms", "slack_mask"}     # the message's clock and the slack flags it derives


def test_the_sensor_and_aircraft_quantities_are_what_their_names_say():
    assert SENSOR_QUANTITIES and set(SENSOR_QUANTITIES) <= {c.name for c in channels.CHANNELS if c.source == "load"}
    assert AIRCRAFT_QUANTITIES and all(q.startswith("ac_") for q in AIRCRAFT_QUANTITIES)
    assert set(AIRCRAFT_QUANTITIES) <= set(QUANTITIES) and "t_s" in LOAD_COLUMNS


def test_the_load_model_outputs_every_load_channel_in_a_unit_of_its_kind():
    by_quantity = {n.rpartition("_")[0]: n.rpartition("_")[2] for n in OUTPUT_NAMES}
    for c in channels.CHANNELS:
        if c.source != "load":
            continue
        assert c.name in by_quantity, f"channel {c.name!r} is not an output of the load model (OUTPUT_NAMES)"
        assert unit_kind(by_quantity[c.name]) == c.kind == unit_kind(c.unit), c.name


def test_the_dialects_load_messages_carry_exactly_the_registrys_fields():
    root = ET.fromstring(generate.XML_PATH.read_text())
    messages = {m.get("name"): [f.get("name") for f in m.iter("field")] for m in root.iter("message")}
    load_messages = {c.mavlink for c in channels.CHANNELS if c.mavlink}
    assert load_messages == {n for n in messages if n != "CONEX_CONTROLLERS"}
    for name in load_messages:
        fields = [f for f in messages[name] if f not in NOT_CHANNELS]
        assert sorted(fields) == sorted(channels.mavlink_fields(name)), name
        assert len(fields) == len(set(fields)), name
    carried = {f for n in load_messages for f in channels.mavlink_fields(n)}
    assert carried == set(LOAD_COLUMNS) - {"t_s"}, "every load column is streamed by one conex message"


def test_a_channel_name_is_a_quantity_and_its_unit_one_of_its_kind():
    for c in channels.CHANNELS:
        assert re.fullmatch(r"[a-zA-Z][a-zA-Z0-9_]*", c.name) and unit_kind(c.unit) == c.kind, c
    assert len(channels.BY_NAME) == len(channels.CHANNELS)
