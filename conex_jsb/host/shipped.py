"""Cargo hooks on any JSBSim aircraft: one shipped inside the ``jsbsim`` package, or one in a user's own
aircraft folder, for the coupling (SlungLoad) to use.

The shipped aircraft files stay where pip put them. :func:`with_hooks` writes a wrapper aircraft folder in
a work folder of your choice: the shipped aircraft's XML with two BODY-frame ``<force>``s added to its
``<external_reactions>`` (created if absent), and symbolic links to the aircraft's other files; JSBSim's
engine and systems paths point at the package's own ``engine`` and ``systems`` folders. Then trim it
(:func:`trimmed_with_load` does all of it), attach ``SlungLoad`` to the two hooks and step both.

A user's own folder (``DIR/NAME/NAME.xml`` declaring the two hook forces itself) is loaded as it is by
:func:`load_folder`; :func:`trim_with_load` trims either kind with the load hanging in its equilibrium.

examples/attach_to_shipped_aircraft.py flies this; tests/host/test_host_shipped_aircraft.py checks it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import jsbsim

from conex_jsb.config import ConfigError
from conex_jsb.host.aircraft import HOOK_FORCE_NAMES
from conex_jsb.host.properties import PROPERTIES, Fdm, PropertyError


def package_root() -> Path:
    return Path(jsbsim.get_default_root_dir())


def shipped_cg_struct_in(aircraft: str) -> tuple[float, float, float]:
    """The empty-weight c.g. the shipped aircraft's ``<mass_balance>`` declares, structural frame, in."""
    root = ET.parse(package_root() / "aircraft" / aircraft / f"{aircraft}.xml").getroot()
    loc = root.find("mass_balance/location[@name='CG']")
    if loc is None:
        raise PropertyError(f"shipped aircraft '{aircraft}' declares no mass_balance CG location")
    unit = loc.get("unit", "IN").upper()
    scale = {"IN": 1.0, "FT": 12.0, "M": 39.3700787}[unit]
    return tuple(scale * float(loc.find(k).text) for k in ("x", "y", "z"))


def default_hooks_struct_in(aircraft: str) -> dict[str, tuple[float, float, float]]:
    """Two hooks on the centre line, 160 in apart about the c.g. station (a CH-47's, docs/model.md), 60 in below it,
    named as the project's CH-47 names them: a demonstration rig, not a real installation."""
    x, y, z = shipped_cg_struct_in(aircraft)
    fwd, aft = HOOK_FORCE_NAMES
    return {fwd: (x - 160.0 / 2.0, 0.0, z - 60.0), aft: (x + 160.0 / 2.0, 0.0, z - 60.0)}


def _force(name: str, xyz_in) -> ET.Element:
    f = ET.Element("force", {"name": name, "frame": "BODY"})
    loc = ET.SubElement(f, "location", {"unit": "IN"})
    d = ET.SubElement(f, "direction")
    for axis, v, dv in zip("xyz", xyz_in, (0.0, 0.0, 1.0)):
        ET.SubElement(loc, axis).text = f"{float(v):.4f}"
        ET.SubElement(d, axis).text = f"{dv:g}"
    return f


def write_wrapper(aircraft: str, work_dir: Path | str, hooks_struct_in: dict[str, tuple[float, float, float]]
                  ) -> Path:
    """Write ``work_dir/aircraft/<aircraft>/`` (see the module doc); returns the wrapper's aircraft folder."""
    src_dir = package_root() / "aircraft" / aircraft
    src = src_dir / f"{aircraft}.xml"
    if not src.exists():
        known = sorted(p.name for p in (package_root() / "aircraft").iterdir() if p.is_dir())
        raise PropertyError(f"aircraft '{aircraft}' is not shipped in the jsbsim package; shipped: {', '.join(known)}")
    tree = ET.parse(src)
    root = tree.getroot()
    ext = root.find("external_reactions")
    if ext is None:
        ext = ET.SubElement(root, "external_reactions")
    taken = {f.get("name") for f in ext.findall("force")}
    for name, xyz in hooks_struct_in.items():
        if name in taken:
            raise PropertyError(f"aircraft '{aircraft}' already declares an external force named '{name}'")
        ext.append(_force(name, xyz))
    dst_dir = Path(work_dir) / "aircraft" / aircraft
    dst_dir.mkdir(parents=True, exist_ok=True)
    for p in src_dir.iterdir():            # the aircraft's other files (systems, resets, ...) by link
        link = dst_dir / p.name
        if p.name != src.name and not link.exists():
            link.symlink_to(p)
    tree.write(dst_dir / f"{aircraft}.xml", encoding="utf-8", xml_declaration=True)
    return dst_dir


def with_hooks(aircraft: str, work_dir: Path | str) -> Fdm:
    """Load the shipped ``aircraft`` with the cargo hooks of :func:`default_hooks_struct_in`."""
    write_wrapper(aircraft, work_dir, default_hooks_struct_in(aircraft))
    root = package_root()
    return Fdm.load(aircraft, aircraft_path=Path(work_dir) / "aircraft", root_dir=root,
                    engine_path=root / "engine", systems_path=root / "systems")


def _first_dir(*candidates: Path) -> Path:
    return next((c for c in candidates if c.is_dir()), candidates[-1])


def check_folder(aircraft_dir: Path | str, aircraft: str, hooks: tuple[str, str]) -> Path:
    """``aircraft_dir/aircraft/aircraft.xml``, checked to exist and to declare both ``hooks`` as
    ``<external_reactions>`` forces; a :class:`ConfigError` naming the value and what is allowed otherwise."""
    d = Path(aircraft_dir)
    if not d.is_dir():
        raise ConfigError(f"--aircraft-dir {d}: no such folder (a JSBSim aircraft folder holding NAME/NAME.xml)")
    xml = d / aircraft / f"{aircraft}.xml"
    if not xml.is_file():
        known = sorted(p.name for p in d.iterdir() if (p / f"{p.name}.xml").is_file())
        raise ConfigError(f"--aircraft {aircraft}: no {xml}; aircraft in {d}: {', '.join(known) or 'none'}")
    if len(hooks) != 2 or len(set(hooks)) != 2:
        raise ConfigError(f"--hooks {','.join(hooks)}: need two different force names FWD,REAR")
    try:
        forces = [f.get("name") for f in ET.parse(xml).getroot().findall("external_reactions/force")]
    except ET.ParseError as err:
        raise ConfigError(f"--aircraft {aircraft}: {xml} is not valid XML: {err}") from None
    missing = [h for h in hooks if h not in forces]
    if missing:
        raise ConfigError(f"--hooks {','.join(hooks)}: {xml} declares no external_reactions force "
                          f"{', '.join(repr(m) for m in missing)}; declared: {', '.join(forces) or 'none'}")
    return xml


def load_folder(aircraft_dir: Path | str, aircraft: str, hooks: tuple[str, str], dt_s: float = 1.0 / 120.0) -> Fdm:
    """Load ``aircraft`` from a user's JSBSim aircraft folder (:func:`check_folder`). Engines and systems: the
    aircraft's own ``Engines``/``Systems`` (or ``systems``) folder, else JSBSim's root layout beside the folder
    (``../engine``, ``../systems``), else the jsbsim package's (as for a wrapped shipped aircraft)."""
    check_folder(aircraft_dir, aircraft, hooks)
    d = Path(aircraft_dir).resolve()
    own, pkg = d / aircraft, package_root()
    engine = _first_dir(own / "Engines", own / "engine", d.parent / "engine", pkg / "engine")
    systems = _first_dir(own / "Systems", own / "systems", d.parent / "systems", pkg / "systems")
    root = d.parent if d.name == "aircraft" else pkg
    return Fdm.load(aircraft, aircraft_path=d, dt_s=dt_s, root_dir=root, engine_path=engine, systems_path=systems)


def trim_with_load(fdm: Fdm, hooks: tuple[str, str], airspeed_kt: float, altitude_ft: float, cfg,
                   flaps_norm: float = 1.0, iterations: int = 2, n_sub: int = 1):
    """Trim a fixed-wing ``fdm`` by JSBSim (full trim) with the load hanging from ``hooks`` in its equilibrium:
    trim, attach (equilibrium under the trimmed hooks, its forces written), trim again with those forces,
    ``iterations`` times. ``flaps_norm`` is commanded first where the aircraft has JSBSim's conventional flap
    property. Returns the SlungLoad."""
    from conex_jsb.host.coupling import SlungLoad

    if flaps_norm and fdm.has(PROPERTIES["flap_cmd_norm"][0]):
        fdm.set("flap_cmd_norm", flaps_norm)   # run the flap actuator out before trimming (the FCS state survives run_ic)
        fdm.set("ic_h_sl_ft", altitude_ft)
        fdm.set("ic_vc_kt", airspeed_kt)
        fdm.run_ic()
        for _ in range(int(round(10.0 / fdm.dt_s))):
            fdm.run()
        fdm.exec.set_sim_time(0.0)     # the flight's clock starts at the trim, not at the flap run-out
    load = None
    for _ in range(iterations + 1):
        fdm.set("ic_h_sl_ft", altitude_ft)
        fdm.set("ic_vc_kt", airspeed_kt)
        fdm.set("ic_gamma_deg", 0.0)
        fdm.run_ic()
        if fdm.has(PROPERTIES["engines_running"][0]):
            fdm.set("engines_running", -1)
            fdm.run_ic()
        fdm.jsbsim_trim(1)         # with the hook forces of the last attach (none the first time) applied
        load = SlungLoad.attach(fdm, hooks=hooks, cfg=cfg, n_sub=n_sub)  # equilibrium under the hooks
    return load


def trimmed_with_load(aircraft: str, work_dir: Path, airspeed_kt: float, altitude_ft: float, cfg,
                      flaps_norm: float = 1.0, iterations: int = 2):
    """The shipped fixed-wing ``aircraft`` with the default hooks, trimmed with the load (:func:`trim_with_load`).
    Returns (fdm, SlungLoad)."""
    fdm = with_hooks(aircraft, work_dir)
    return fdm, trim_with_load(fdm, HOOK_FORCE_NAMES, airspeed_kt, altitude_ft, cfg, flaps_norm, iterations)
