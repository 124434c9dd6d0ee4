"""The names of the controller signals every output of a run shares (no heavy imports: the telemetry reads
them without loading the controllers).

Each controller block has a command signal, a column of the run's CSV (``signals()`` of the block, unit in
the name), and an on flag (1 engaged, 0 off at the last step). The flags carry no unit, so they are not CSV
columns: they go to the telemetry, where they become the "ACH on" / "off" events. MAVLink's
CONEX_CONTROLLERS message has exactly these fields (mavlink/conex.xml; tests/telemetry/test_dialect.py
checks it), MCAP's ``/conex/controllers`` carries them with the blocks' other signals, and ``log export``
returns the command columns under the same names.
"""

ACH_COMMAND = "ach_y_cmd_ft"            # the ACH's lateral hook command, ft (added to the open-loop input)
ACH_ON = "ach_on"
CLC_LENGTH = "clc_length_rear_ft"       # the rear cables' commanded unstretched length, ft
CLC_ON = "clc_on"

#: Every controller signal the telemetry carries, in the order of CONEX_CONTROLLERS' fields.
TELEMETRY_SIGNALS = (ACH_COMMAND, CLC_LENGTH, ACH_ON, CLC_ON)
#: (on flag, the controller's name in events)
SWITCHES = ((ACH_ON, "ACH"), (CLC_ON, "cable-length controller"))
