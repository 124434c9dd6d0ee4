"""MAVLink: the conex dialect (conex.xml, generated conex_dialect.py), the streamer and the monitor's receive path."""
from .streamer import MavlinkSink  # noqa: F401
