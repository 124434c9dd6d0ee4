"""JSBSim's own tools fly the CH-47: the generated initialization file and script (committed == generated) run
in the jsbsim executable and hold the trim; fly --flightgear sends FGNetFDM packets to a real UDP socket."""

import csv
import math
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from conex_jsb.host import jsbsim_script
from conex_jsb.host.aircraft import PROJECT_ROOT

BIN = Path(sys.executable).parent


def _jsbsim() -> str:
    return str(BIN / "jsbsim") if (BIN / "jsbsim").exists() else shutil.which("jsbsim")


# the trim's values agree to ~1e-8 across numpy/scipy releases and machines (a fresh install moved the script's
# differential collective from -0.70629339 to -0.70629338 deg); a changed model moves them by far more
_DECIMAL = re.compile(r"-?\d+\.\d+")
TRIM_ATOL = 1e-6   # in the file's units (deg, ft, ft/s)


def _assert_generated(path: Path, generated: str) -> None:
    """``path`` holds ``generated``: the same text, its decimal numbers within TRIM_ATOL (the worst named)."""
    committed = path.read_text()
    hint = "regenerate: python -m conex_jsb.host.aircraft"
    assert _DECIMAL.split(committed) == _DECIMAL.split(generated), f"{path.name}: text differs ({hint})"
    pairs = [(float(a), float(b)) for a, b in zip(_DECIMAL.findall(committed), _DECIMAL.findall(generated))]
    worst = max(pairs, key=lambda ab: abs(ab[0] - ab[1]))
    assert abs(worst[0] - worst[1]) <= TRIM_ATOL, (f"{path.name}: committed {worst[0]!r}, generated {worst[1]!r} "
                                                  f"(|difference| > {TRIM_ATOL}; {hint})")


def test_generated_initfile_and_script_are_committed():
    """The committed files are what the trim generates now, to the trim's reproducibility across library
    releases (regenerate: python -m conex_jsb.host.aircraft)."""
    setup = jsbsim_script.trimmed_setup()
    _assert_generated(jsbsim_script.INIT_PATH, jsbsim_script.generate_initfile(setup))
    _assert_generated(jsbsim_script.SCRIPT_PATH, jsbsim_script.generate_script(setup))


def test_a_changed_trim_value_fails_the_committed_check(tmp_path):
    """The check can fail: a number off by 1e-5 is named with both values."""
    path = tmp_path / "script.xml"
    path.write_text('<set value="-0.70629339"/> <set value="1.5"/>')
    _assert_generated(path, '<set value="-0.70629338"/> <set value="1.5"/>')
    with pytest.raises(AssertionError, match="committed -0.70629339, generated -0.70628339"):
        _assert_generated(path, '<set value="-0.70628339"/> <set value="1.5"/>')


def test_jsbsim_executable_flies_the_script_on_the_autopilot(tmp_path):
    """jsbsim --root=. --script=scripts/ch47_60kt.xml: the script's <output> CSV holds 60 kt within 5 kt and
    1000 ft within 100 ft for at least 30 s with the autopilot engaged."""
    script = jsbsim_script.SCRIPT_PATH.relative_to(PROJECT_ROOT)
    run = subprocess.run([_jsbsim(), "--root=.", f"--script={script}", f"--outputpath={tmp_path}"],
                         cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    rows = list(csv.DictReader((tmp_path / jsbsim_script.OUTPUT_NAME).open()))
    t = [float(r["Time"]) for r in rows]
    v = [float(r["/fdm/jsbsim/velocities/vtrue-kts"]) for r in rows]
    h = [float(r["/fdm/jsbsim/position/h-sl-ft"]) for r in rows]
    engaged = [float(r["/fdm/jsbsim/ap/ch47/engage"]) for r in rows]
    assert t[-1] - t[0] >= 30.0 and t[-1] >= jsbsim_script.SCRIPT_END_S - 0.2
    assert all(e == 1.0 for tt, e in zip(t, engaged) if tt >= 0.1), "the autopilot did not engage"
    dv = max(abs(x - jsbsim_script.SCRIPT_AIRSPEED_KT) for x in v)
    dh = max(abs(x - jsbsim_script.SCRIPT_ALTITUDE_FT) for x in h)
    assert dv < 5.0 and dh < 100.0, f"worst airspeed deviation {dv:.3f} kt, altitude {dh:.3f} ft"
    print(f"jsbsim script over {t[-1]:.0f} s: worst airspeed deviation {dv:.4f} kt, altitude {dh:.4f} ft")


FGNETFDM_VERSION = 24   # JSBSim's net_fdm.hxx (FG_NET_FDM_VERSION); network byte order


def test_fly_flightgear_sends_fgnetfdm_packets(tmp_path):
    """A real UDP socket on 127.0.0.1 receives JSBSim's native FlightGear packets from `conex-jsb fly
    --flightgear`: version, position near the trimmed start (the run's origin, 1000 ft), moving north at 60 kt."""
    from conex_jsb.telemetry.settings import load_settings
    origin = load_settings().mavlink
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(1.0)
    port = sock.getsockname()[1]
    packets: list[bytes] = []
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            try:
                packets.append(sock.recv(4096))
            except socket.timeout:
                pass
    th = threading.Thread(target=receive)
    th.start()
    try:
        run = subprocess.run([str(BIN / "conex-jsb"), "fly", "--airspeed", "60", "--duration", "2", "--out",
                              str(tmp_path / "f.csv"), "--flightgear", f"127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=600)
    finally:
        stop.set()
        th.join()
        sock.close()
    assert run.returncode == 0, run.stderr
    # 60 Hz of simulated time over 2 s (the trim's evaluations are not sent)
    assert 110 <= len(packets) <= 130, len(packets)
    decoded = [struct.unpack(">IIddd", p[:32]) + struct.unpack(">ffff", p[32:48]) for p in packets]
    for version, _pad, lon, lat, alt_m, agl_m, phi, theta, psi in decoded:
        assert version == FGNETFDM_VERSION
        lat0, lon0 = math.radians(origin.origin_lat_deg), math.radians(origin.origin_lon_deg)
        assert abs(lon - lon0) < 1e-4 and 0.0 <= lat - lat0 < 1e-4 and abs(alt_m - 304.8) < 3.0
        assert abs(agl_m - alt_m) < 0.01          # terrain at sea level (JSBSim: 2 mm apart off the equator)
        assert abs(math.degrees(phi)) < 5.0 and abs(math.degrees(theta)) < 15.0
    # heading north at ~60 kt: latitude grows by about 2 s * 101 ft/s over the Earth's radius
    dlat_ft = (decoded[-1][3] - decoded[0][3]) * 20.9e6
    assert 150.0 < dlat_ft < 260.0, dlat_ft
