"""The controller signals every output of a run shares, from the registry (no heavy imports: the telemetry reads
them without loading the controllers).

Each controller has a command signal, a column of the run's CSV (``signals()`` of its block, unit in the name),
and an on flag (1 engaged, 0 off at the last step). The flags carry no unit, so they are not CSV columns: they
go to the telemetry, where they become the "ACH on" / "off" events. MAVLink's CONEX_CONTROLLERS message has
exactly these fields (mavlink/conex.xml, its controllers' part generated from the registry;
tests/telemetry/test_dialect.py checks it), MCAP's ``/conex/controllers`` carries them with the blocks' other
signals (every name with a controller's prefix), and ``log export`` returns the command columns.
"""

from .registry import CONTROLLERS

#: Every controller signal the telemetry carries, in the order of CONEX_CONTROLLERS' fields: the commands, then
#: the on flags.
TELEMETRY_SIGNALS = tuple(s.command.name for s in CONTROLLERS) + tuple(s.on.name for s in CONTROLLERS)
#: (on flag, the controller's name in events)
SWITCHES = tuple((s.on.name, s.label) for s in CONTROLLERS)
#: The prefixes of the controllers' signals (``ach_input_rad``, ``clc_integral_ft``, ...).
PREFIXES = tuple(f"{s.prefix}_" for s in CONTROLLERS)
