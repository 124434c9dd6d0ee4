"""MAVLink out: the conex dialect (conex.xml, generated module conex_dialect.py),
the streamer (MavlinkSink) and the receive path the monitor uses (LinkReceiver)."""
from .streamer import MavlinkSink, NAMED_VALUES, read_signing_key
from .receiver import LinkReceiver, LinkStats

__all__ = ["MavlinkSink", "NAMED_VALUES", "read_signing_key", "LinkReceiver", "LinkStats"]
