"""A user's own JSBSim aircraft folder flies with the load: `conex-jsb fly --aircraft-dir DIR --aircraft NAME
--hooks FWD,REAR` on a copy of the jsbsim package's 737 with two hook forces added under the user's names, and
on a copy of the project's CH-47 with its hooks renamed; missing folder/aircraft/hooks are one-line errors."""

import csv
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conex_jsb.host.properties import AIRCRAFT_PATH
from conex_jsb.host.shipped import _force, default_hooks_struct_in, package_root

CLI = str(Path(sys.executable).parent / "conex-jsb")


def _cli(*argv, cwd):
    return subprocess.run([CLI, "fly", *argv], cwd=cwd, capture_output=True, text=True, timeout=600)


def _user_737(folder: Path) -> Path:
    """The 737 copied as a user would, its socket <input>s dropped (ports), two BODY forces added."""
    dst = folder / "aircraft" / "737"
    shutil.copytree(package_root() / "aircraft" / "737", dst)
    tree = ET.parse(dst / "737.xml")
    root = tree.getroot()
    for el in root.findall("input"):
        root.remove(el)
    ext = root.find("external_reactions")
    if ext is None:
        ext = ET.SubElement(root, "external_reactions")
    hooks = default_hooks_struct_in("737")
    ext.append(_force("sling_front", hooks["hook_fwd"]))
    ext.append(_force("sling_rear", hooks["hook_aft"]))
    tree.write(dst / "737.xml", encoding="utf-8", xml_declaration=True)
    return folder / "aircraft"


def test_user_737_flies_with_the_load(tmp_path):
    d = _user_737(tmp_path / "mine")
    out = tmp_path / "u.csv"
    run = _cli("--aircraft-dir", str(d), "--aircraft", "737", "--hooks", "sling_front,sling_rear",
               "--airspeed", "140", "--duration", "5", "--load", "conex-4k", "--out", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader(out.open()))
    assert len(rows) >= 100
    assert float(rows[0]["t_s"]) == pytest.approx(0.0, abs=1e-9)
    v = [float(r["airspeed_kt"]) for r in rows]
    assert all(abs(x - v[0]) < 3.0 for x in v) and 135.0 < v[0] < 150.0   # calibrated 140 kt at 1000 ft
    total_lb = [sum(float(r[f"T{i}_lb"]) for i in range(1, 5)) for r in rows]
    assert all(3000.0 < t < 16000.0 for t in total_lb), (min(total_lb), max(total_lb))   # the 4K CONEX hangs on


def test_user_ch47_with_renamed_hooks_flies_on_its_autopilot(tmp_path):
    d = tmp_path / "fleet"
    shutil.copytree(AIRCRAFT_PATH / "ch47", d / "ch47")
    xml = d / "ch47" / "ch47.xml"
    xml.write_text(xml.read_text().replace('name="hook_fwd"', 'name="front"').replace('name="hook_aft"', 'name="rear"'))
    out = tmp_path / "c.csv"
    run = _cli("--aircraft-dir", str(d), "--aircraft", "ch47", "--hooks", "front,rear", "--airspeed", "60",
               "--duration", "3", "--out", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader(out.open()))
    assert len(rows) >= 60 and abs(float(rows[-1]["airspeed_kt"]) - 60.0) < 1.0
    assert 0.3 < float(rows[-1]["tau_fwd_g"]) < 1.5


@pytest.mark.parametrize("argv, message", [
    (["--aircraft-dir", "{d}", "--aircraft", "737"], "declares no external_reactions force 'hook_fwd', 'hook_aft'; "
                                                     "declared: sling_front, sling_rear"),
    (["--aircraft-dir", "{d}", "--aircraft", "747", "--hooks", "sling_front,sling_rear"],
     "--aircraft 747: no {d}/747/747.xml; aircraft in {d}: 737"),
    (["--aircraft-dir", "{d}/nowhere", "--aircraft", "737"], "--aircraft-dir {d}/nowhere: no such folder"),
    (["--aircraft-dir", "{d}"], "needs --aircraft NAME"),
    (["--aircraft-dir", "{d}", "--aircraft", "737", "--hooks", "sling_front"], "need two different force names"),
])
def test_user_aircraft_errors_are_one_line(tmp_path, argv, message):
    d = _user_737(tmp_path / "mine")
    out = tmp_path / "x.csv"
    run = _cli(*(a.format(d=d) for a in argv), "--duration", "1", "--out", str(out), cwd=tmp_path)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    assert message.format(d=d) in lines[0]
    assert not out.exists()
