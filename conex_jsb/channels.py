"""The channels: every quantity a run records, once. A channel's name is its quantity (docs/model.md); a run file's
column is ``name_unit``. From this table come the run files' quantities and units (runfile.QUANTITIES, the reader
and the writer), the telemetry's load columns (telemetry/sink.py LOAD_COLUMNS: MCAP, MAVLink, ``log export``),
the conex MAVLink messages' load fields (telemetry/mavlink/conex.xml, held to this table by a test), the load's
instruments a sensor effect may act on (effects.SENSOR_QUANTITIES) and the aircraft's (AIRCRAFT_QUANTITIES).
The load model's output vector (load/model.py OUTPUT_NAMES, its compiled layout) holds every load channel in
its internal unit (a test checks). Pure data: no I/O, nothing heavy imported.

A controller's signals are not here: each controller module declares its own (sim/stages.py); a flight's air
data are the host's (host/air.py).
"""

from __future__ import annotations

from dataclasses import dataclass

LOAD_STATE, HOOK_FORCES, CABLE_TENSIONS = "CONEX_LOAD_STATE", "CONEX_HOOK_FORCES", "CONEX_CABLE_TENSIONS"


@dataclass(frozen=True)
class Channel:
    """One recorded quantity: ``kind`` (units.py's unit kinds) and ``unit``, the unit a run file writes;
    ``source`` "time", "load" (the load, its hooks and rig: the load model's outputs) or "aircraft" (a flight's
    host); ``sensor``: an instrument on the load that a sensor effect (bias, scale, delay) may act on;
    ``mavlink``: the conex MAVLink message that carries it (None: no message)."""

    name: str
    kind: str
    unit: str
    source: str = "load"
    sensor: bool = False
    mavlink: str | None = None

    @property
    def column(self) -> str:
        return f"{self.name}_{self.unit}"


def _load(names: str, kind: str, unit: str, sensor: bool = False, mavlink: str | None = None) -> list[Channel]:
    return [Channel(n, kind, unit, "load", sensor, mavlink) for n in names.split()]


def _aircraft(names: str, kind: str, unit: str) -> list[Channel]:
    return [Channel(n, kind, unit, "aircraft") for n in names.split()]


#: Every channel, in the order a run file writes them.
CHANNELS: tuple[Channel, ...] = (
    Channel("t", "time", "s", "time"),
    *_load("airspeed", "velocity", "kt", mavlink=LOAD_STATE),
    *_load("y_hook_fwd y_cmd", "length", "ft", mavlink=HOOK_FORCES),
    *_load("phi theta psi", "angle", "deg", sensor=True, mavlink=LOAD_STATE),
    *_load("p q r", "angular_rate", "dps", sensor=True, mavlink=LOAD_STATE),
    *_load("tau_fwd tau_rear", "force_ratio", "g", sensor=True, mavlink=HOOK_FORCES),
    *_load("theta_fwd phi_fwd theta_rear phi_rear", "angle", "deg", sensor=True, mavlink=HOOK_FORCES),
    *_load("T1 T2 T3 T4", "force", "lb", sensor=True, mavlink=CABLE_TENSIONS),
    *_load("x y z", "length", "ft", mavlink=LOAD_STATE),
    *_load("u v w", "velocity", "fps", mavlink=LOAD_STATE),
    # a flight: the aircraft (B) c.g. position and velocity in E, attitude of B relative to E, body rates
    *_aircraft("ac_x ac_y ac_z", "length", "ft"),
    *_aircraft("ac_vx ac_vy ac_vz", "velocity", "fps"),
    *_aircraft("ac_phi ac_theta ac_psi", "angle", "deg"),
    *_aircraft("ac_p ac_q ac_r", "angular_rate", "dps"),
)
BY_NAME = {c.name: c for c in CHANNELS}

#: quantity -> (kind, unit a run file writes)
QUANTITIES: dict[str, tuple[str, str]] = {c.name: (c.kind, c.unit) for c in CHANNELS}
#: the aircraft's quantities (a flight's), in order
AIRCRAFT_QUANTITIES = tuple(c.name for c in CHANNELS if c.source == "aircraft")
#: the load's instruments a sensor effect may act on, in order
SENSOR_QUANTITIES = tuple(c.name for c in CHANNELS if c.sensor)
#: the columns every recorded sample of the load carries (the telemetry's), in order
LOAD_COLUMNS = tuple(c.column for c in CHANNELS if c.source in ("time", "load"))


def mavlink_fields(message: str) -> tuple[str, ...]:
    """The columns the conex MAVLink message ``message`` carries, in the table's order."""
    return tuple(c.column for c in CHANNELS if c.mavlink == message)
