"""`conex-jsb fly --flightgear HOST:PORT --realtime 1`: JSBSim's FlightGear packets, received on a real UDP
socket on 127.0.0.1, come at 60 Hz of wall time over the whole flight (paced like every live output);
without --realtime the command warns once that FlightGear is not paced."""
import socket
import subprocess
import threading
import time

from test_cli_tunnel_telemetry import CLI

DURATION_S = 4.0
RATE_HZ = 60.0          # host/flightgear.py FLIGHTGEAR_RATE_HZ


def _fly(tmp_path, *extra):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    arrivals, stop = [], threading.Event()

    def receive():
        while not stop.is_set():
            try:
                sock.recv(4096)
                arrivals.append(time.monotonic())
            except socket.timeout:
                pass
    th = threading.Thread(target=receive, daemon=True)
    th.start()
    try:
        res = subprocess.run([CLI, "fly", "--airspeed", "80", "--duration", str(DURATION_S), "--out",
                              str(tmp_path / "f.csv"), "--flightgear", f"127.0.0.1:{sock.getsockname()[1]}", *extra],
                             capture_output=True, text=True, timeout=300)
    finally:
        stop.set()
        th.join(2)
        sock.close()
    assert res.returncode == 0, res.stderr
    return arrivals, res.stderr


def test_flightgear_is_paced_at_60_hz_of_wall_time(tmp_path):
    arrivals, err = _fly(tmp_path, "--realtime", "1")
    assert "--flightgear without --realtime" not in err
    span = arrivals[-1] - arrivals[0]
    assert span >= 0.9 * DURATION_S, f"{len(arrivals)} packets over {span:.2f} s"
    rate = (len(arrivals) - 1) / span
    assert abs(rate / RATE_HZ - 1.0) <= 0.1, f"{rate:.1f} Hz"


def test_unpaced_flightgear_warns_once(tmp_path):
    arrivals, err = _fly(tmp_path)
    assert sum("--flightgear without --realtime" in line for line in err.splitlines()) == 1, err
    assert arrivals
