"""JSBSim's native FlightGear output (FGOutputFG: one FGNetFDM packet per output step over UDP), so that
FlightGear shows the aircraft JSBSim flies. No heavy imports: the command line reads the default here."""

from __future__ import annotations

from pathlib import Path

FLIGHTGEAR_DEFAULT = "127.0.0.1:5550"   # FlightGear's --native-fdm=socket,in,RATE,,5550,udp convention
FLIGHTGEAR_RATE_HZ = 60.0


def flightgear_directive(host_port: str) -> str:
    """A JSBSim output directive for its native FlightGear output (FGOutputFG, the FGNetFDM packet over UDP)
    to ``HOST:PORT``; FlightGear receives it with ``--fdm=null --native-fdm=socket,in,RATE,,PORT,udp``."""
    from conex_jsb.config import ConfigError
    host, sep, port = host_port.rpartition(":")
    if not sep or not host or not port.isdigit() or not (0 < int(port) < 65536):
        raise ConfigError(f"--flightgear {host_port!r}: expected HOST:PORT with a port 1..65535, "
                          f"e.g. {FLIGHTGEAR_DEFAULT}")
    return (f'<?xml version="1.0"?>\n<output name="{host}" type="FLIGHTGEAR" protocol="UDP" port="{int(port)}"'
            f' rate="{FLIGHTGEAR_RATE_HZ:g}"/>\n')


def add_flightgear_output(fdm, host_port: str) -> None:
    """Stream the flight to FlightGear at ``HOST:PORT`` (:func:`flightgear_directive`). JSBSim reads the
    directive file at once; its next ``run_ic`` opens the socket (so call this before the trim)."""
    import tempfile
    text = flightgear_directive(host_port)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flightgear_output.xml"
        path.write_text(text, encoding="utf-8")
        if not fdm.exec.set_output_directive(str(path)):
            raise RuntimeError(f"JSBSim did not accept the FlightGear output directive {text.strip()}")
