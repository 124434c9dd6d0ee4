"""Generate the JSBSim definition of the CH-47-like host, aircraft/ch47/ch47.xml, from the preset.

Every number in the XML comes from ``[host.ch47]`` of ``conex_jsb/presets/ch47.toml`` (through
:func:`conex_jsb.config.load_config`), and each XML line that carries one names the preset key, so
its provenance (paper/public/estimate) is the comment beside that key. Run::

    python -m conex_jsb.host.aircraft          # rewrites aircraft/ch47/ (and scripts/, conex_jsb.host.jsbsim_script)

The rotor model (docs/host.md) is a quasi-static blade-element/momentum model written as JSBSim
``<function>``s in the ``<aerodynamics>`` section; each rotor's body-axis force components act at its
hub through ``<external_reactions>`` forces, so JSBSim itself computes the moments r x F.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from conex_jsb import __version__
from conex_jsb.config import load_config
from conex_jsb.frames import structural_to_body
from conex_jsb.units import DEG_PER_RAD, RAD_PER_DEG, deg_to_rad, fps_to_kt, ft_to_in, in_to_ft

AIRCRAFT_NAME = "ch47"
PROJECT_ROOT = Path(__file__).resolve().parents[2]
XML_PATH = PROJECT_ROOT / "aircraft" / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml"

# Names of the external forces the hooks use (the coupling looks them up by these names).
HOOK_FORCE_NAMES = ("hook_fwd", "hook_aft")

# <fileheader> of the generated files (JSBSim's aircraft-file convention). The creation date is the day these
# files were first generated with a header; the version is the package's. The project declares no license:
# the header says so rather than invent one.
FILE_CREATION_DATE = "2026-12-18"
LICENSE_NAME = "none declared by the conex-jsb project (all rights reserved until it chooses one)"
LICENSE_URL = "https://choosealicense.com/no-permission/"
PAPER_TITLE = ("Examination of dynamic characteristics of a CONEX container in dual point carriage from "
               "simulation and wind tunnel test")


def fileheader(description: str, *notes: str) -> str:
    """A JSBSim ``<fileheader>``: author, creation date, version, license, description, notes, the paper."""
    i2 = "    "
    lines = ["  <fileheader>", f"{i2}<author>conex-jsb</author>",
             f"{i2}<filecreationdate>{FILE_CREATION_DATE}</filecreationdate>",
             f"{i2}<version>conex-jsb {__version__}</version>",
             f"{i2}<license>", f"{i2}  <licenseName>{LICENSE_NAME}</licenseName>",
             f"{i2}  <licenseURL>{LICENSE_URL}</licenseURL>", f"{i2}</license>",
             f"{i2}<description>{description}</description>",
             *(f"{i2}<note>{n}</note>" for n in notes),
             f'{i2}<reference refID="paper" author="see paper.txt" title="{PAPER_TITLE}" date="n/a"/>',
             "  </fileheader>"]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Ch47Geometry:
    """Structural-frame positions (in; x aft, y right, z up) derived from the preset."""

    cg_in: tuple[float, float, float]
    fwd_hub_in: tuple[float, float, float]
    aft_hub_in: tuple[float, float, float]
    fwd_hook_in: tuple[float, float, float]
    aft_hook_in: tuple[float, float, float]

    def body_ft(self, p_in: tuple[float, float, float]) -> tuple[float, float, float]:
        """A structural point relative to the c.g. in body axes (ft; x fwd, y right, z down)."""
        x, y, z = in_to_ft(structural_to_body.py_func(np.array(p_in, float), np.array(self.cg_in, float), np.empty(3)))
        return float(x), float(y), float(z)


def host_section(host: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``[host.ch47]`` section (validated by the project configuration)."""
    if host is not None:
        return dict(host)
    return load_config().section("host.ch47")


def geometry(host: Mapping[str, Any] | None = None) -> Ch47Geometry:
    h = host_section(host)
    g = h["geometry"]
    wl_fwd_hub = g["fwd_hub_waterline_in"]
    return Ch47Geometry(
        cg_in=(h["cg_station_in"], 0.0, g["cg_waterline_in"]),
        fwd_hub_in=(h["fwd_hub_station_in"], 0.0, wl_fwd_hub),
        aft_hub_in=(h["aft_hub_station_in"], 0.0, wl_fwd_hub + ft_to_in(h["aft_hub_raise_ft"])),
        fwd_hook_in=(h["fwd_hook_station_in"], 0.0, g["hook_waterline_in"]),
        aft_hook_in=(h["aft_hook_station_in"], 0.0, g["hook_waterline_in"]),
    )


# --- a tiny builder for JSBSim function XML ---------------------------------------------------------------
def _p(name: str) -> str:
    return f"<property>{name}</property>"


def _v(x: float) -> str:
    return f"<value>{x:.10g}</value>"


def _op(tag: str, *args: str) -> str:
    return f"<{tag}>" + "".join(args) + f"</{tag}>"


def _fn(name: str, body: str, doc: str) -> str:
    return f'    <!-- {doc} -->\n    <function name="{name}">\n      {body}\n    </function>\n'


def _rotor_functions(tag: str, h: Mapping[str, Any], geo: Ch47Geometry, sign_dcoll: float,
                     sign_dlat: float) -> str:
    """JSBSim functions for one rotor; properties under ch47/rotor-<tag>/."""
    r = h["rotor"]
    radius = h["rotor_radius_ft"]
    omega = h["rotor_rpm"] * 2.0 * math.pi / 60.0
    vtip = omega * radius
    area = math.pi * radius ** 2
    sigma = h["rotor_blades"] * h["rotor_chord_ft"] / (math.pi * radius)
    k_ct = r["lift_curve_slope_per_rad"] * sigma / 2.0
    twist = deg_to_rad(r["blade_twist_deg"])
    # Momentum-theory hover inflow of one rotor carrying half the gross weight at sea level (the
    # linearisation point of the induced inflow: lambda_i = C_T / (2 sqrt(mu^2 + lambda_ref^2))).
    ct_ref = 0.5 * h["gross_weight_lb"] / (0.0023769 * area * vtip ** 2)
    lam_ref = math.sqrt(ct_ref / 2.0)
    hub = geo.fwd_hub_in if tag == "fwd" else geo.aft_hub_in
    xh, yh, zh = geo.body_ft(hub)
    tilt = deg_to_rad(h["fwd_shaft_tilt_deg"] if tag == "fwd" else h["aft_shaft_tilt_deg"])
    lag = 16.0 / (r["lock_number"] * omega)
    pre = f"ch47/rotor-{tag}"
    d2r = RAD_PER_DEG
    out = [f"    <!-- ===== {tag} rotor: hub at body ({xh:.4f}, {yh:.4f}, {zh:.4f}) ft from the c.g. "
           f"(preset {tag}_hub_station_in, geometry.fwd_hub_waterline_in, aft_hub_raise_ft);"
           f" tip speed {vtip:.3f} ft/s (rotor_rpm, rotor_radius_ft); solidity {sigma:.5f}"
           f" (rotor_blades, rotor_chord_ft) ===== -->\n"]
    u, v, w = "velocities/u-aero-fps", "velocities/v-aero-fps", "velocities/w-aero-fps"
    p, q, rr = "velocities/p-aero-rad_sec", "velocities/q-aero-rad_sec", "velocities/r-aero-rad_sec"
    # hub air-relative velocity, body axes: v + omega x r_hub
    out.append(_fn(f"{pre}/u-fps", _op("sum", _p(u), _op("product", _p(q), _v(zh)),
                                          _op("product", _p(rr), _v(-yh))), "hub u = u + q z_h - r y_h"))
    out.append(_fn(f"{pre}/v-fps", _op("sum", _p(v), _op("product", _p(rr), _v(xh)),
                                          _op("product", _p(p), _v(-zh))), "hub v = v + r x_h - p z_h"))
    out.append(_fn(f"{pre}/w-fps", _op("sum", _p(w), _op("product", _p(p), _v(yh)),
                                          _op("product", _p(q), _v(-xh))), "hub w = w + p y_h - q x_h"))
    out.append(_fn(f"{pre}/mu-x", _op("product", _p(f"{pre}/u-fps"), _v(1.0 / vtip)), "advance ratio, x"))
    out.append(_fn(f"{pre}/mu-y", _op("product", _p(f"{pre}/v-fps"), _v(1.0 / vtip)), "advance ratio, y"))
    out.append(_fn(f"{pre}/mu2", _op("sum", _op("pow", _p(f"{pre}/mu-x"), _v(2)),
                                        _op("pow", _p(f"{pre}/mu-y"), _v(2))), "mu^2"))
    # blade root collective (rad): mean collective -/+ differential collective
    out.append(_fn(f"{pre}/theta0-rad",
                   _op("product", _v(d2r), _op("sum", _p("fcs/ch47/collective-deg"),
                                                 _op("product", _v(sign_dcoll), _p("fcs/ch47/diff-collective-deg")))),
                   f"root collective = collective {'+' if sign_dcoll > 0 else '-'} differential collective"))
    # disk longitudinal tilt due to shaft + cyclic (rad, forward positive), the inflow's reference plane
    out.append(_fn(f"{pre}/tilt-cmd-rad",
                   _op("sum", _v(tilt), _op("product", _v(d2r), _p("fcs/ch47/long-cyclic-deg"))),
                   f"shaft tilt ({tag}_shaft_tilt_deg) + longitudinal cyclic, forward positive"))
    out.append(_fn(f"{pre}/lambda-c",
                   _op("product", _v(1.0 / vtip),
                       _op("difference", _op("product", _p(f"{pre}/u-fps"), _op("sin", _p(f"{pre}/tilt-cmd-rad"))),
                           _op("product", _p(f"{pre}/w-fps"), _op("cos", _p(f"{pre}/tilt-cmd-rad"))))),
                   "inflow ratio from the free stream through the disk (down positive)"))
    out.append(_fn(f"{pre}/vn", _op("pow", _op("sum", _p(f"{pre}/mu2"), _v(lam_ref ** 2)), _v(0.5)),
                   f"sqrt(mu^2 + lambda_ref^2); lambda_ref = {lam_ref:.6f} (hover, half of gross_weight_lb)"))
    # C_T = K (A - lambda_c/2) / (1 + K/(4 vn)),  A = theta0 (1/3 + mu^2/2) + twist (1 + mu^2)/4
    a_term = _op("sum",
                 _op("product", _p(f"{pre}/theta0-rad"), _op("sum", _v(1.0 / 3.0), _op("product", _v(0.5), _p(f"{pre}/mu2")))),
                 _op("product", _v(twist / 4.0), _op("sum", _v(1.0), _p(f"{pre}/mu2"))),
                 _op("product", _v(-0.5), _p(f"{pre}/lambda-c")))
    out.append(_fn(f"{pre}/ct",
                   _op("quotient", _op("product", _v(k_ct), a_term),
                       _op("sum", _v(1.0), _op("quotient", _v(k_ct / 4.0), _p(f"{pre}/vn")))),
                   f"thrust coefficient, blade element (a sigma / 2 = {k_ct:.6f}: lift_curve_slope_per_rad,"
                   f" solidity; twist from rotor.blade_twist_deg) with linearised momentum inflow"))
    out.append(_fn(f"{pre}/lambda", _op("sum", _p(f"{pre}/lambda-c"),
                                           _op("quotient", _p(f"{pre}/ct"), _op("product", _v(2.0), _p(f"{pre}/vn")))),
                   "total inflow ratio"))
    out.append(_fn(f"{pre}/thrust-lbs",
                   _op("product", _p(f"{pre}/ct"), _p("atmosphere/rho-slugs_ft3"), _v(area * vtip ** 2)),
                   "T = C_T rho A (Omega R)^2"))
    # flapping (rad) relative to the shaft: flap-back from in-plane velocity, lag from body rate
    flap_gain = _op("quotient",
                    _op("product", _v(2.0), _op("sum", _op("product", _v(4.0 / 3.0), _p(f"{pre}/theta0-rad")),
                                                 _v(twist), _op("product", _v(-1.0), _p(f"{pre}/lambda")))),
                    _op("difference", _v(1.0), _op("product", _v(0.5), _p(f"{pre}/mu2"))))
    out.append(_fn(f"{pre}/flap-gain", flap_gain, "2 (4/3 theta0 + twist - lambda) / (1 - mu^2/2)"))
    out.append(_fn(f"{pre}/tilt-x-rad",
                   _op("sum", _p(f"{pre}/tilt-cmd-rad"),
                       _op("product", _v(-1.0), _p(f"{pre}/flap-gain"), _p(f"{pre}/mu-x")),
                       _op("product", _v(lag), _p(q))),
                   f"disk tilt forward: shaft + cyclic - flap-back + disk lag 16/(gamma Omega) q = {lag:.6f} q"))
    out.append(_fn(f"{pre}/tilt-y-rad",
                   _op("sum",
                       _op("product", _v(d2r), _op("sum", _p("fcs/ch47/lat-cyclic-deg"),
                                                     _op("product", _v(sign_dlat), _p("fcs/ch47/diff-lat-cyclic-deg")))),
                       _op("product", _v(-1.0), _p(f"{pre}/flap-gain"), _p(f"{pre}/mu-y")),
                       _op("product", _v(-lag), _p(p))),
                   f"disk tilt right: lateral cyclic {'+' if sign_dlat > 0 else '-'} differential lateral cyclic"
                   " - flap-away from side velocity - disk lag p"))
    h_gain = sigma * r["profile_drag_coefficient"] / 4.0 * area * vtip ** 2
    out.append(_fn(f"{pre}/fx-lbs",
                   _op("sum", _op("product", _p(f"{pre}/thrust-lbs"), _op("sin", _p(f"{pre}/tilt-x-rad")),
                                  _op("cos", _p(f"{pre}/tilt-y-rad"))),
                       _op("product", _v(-h_gain), _p("atmosphere/rho-slugs_ft3"), _p(f"{pre}/mu-x"))),
                   "body x force: tilted thrust + profile H-force (sigma cd0/4 rho A (Omega R)^2 mu;"
                   " rotor.profile_drag_coefficient)"))
    out.append(_fn(f"{pre}/fy-lbs",
                   _op("sum", _op("product", _p(f"{pre}/thrust-lbs"), _op("sin", _p(f"{pre}/tilt-y-rad"))),
                       _op("product", _v(-h_gain), _p("atmosphere/rho-slugs_ft3"), _p(f"{pre}/mu-y"))),
                   "body y force"))
    out.append(_fn(f"{pre}/fz-lbs",
                   _op("product", _v(-1.0), _p(f"{pre}/thrust-lbs"), _op("cos", _p(f"{pre}/tilt-x-rad")),
                       _op("cos", _p(f"{pre}/tilt-y-rad"))),
                   "body z force (thrust acts up, -z)"))
    return "".join(out)


def _xyz(p: tuple[float, float, float], indent: str = "        ") -> str:
    return (f'{indent}<location unit="IN"><x>{p[0]:.4f}</x><y>{p[1]:.4f}</y><z>{p[2]:.4f}</z></location>')


def generate(host: Mapping[str, Any] | None = None) -> str:
    """The ch47.xml text for a ``[host.ch47]`` section (default: the project preset)."""
    h = host_section(host)
    geo = geometry(h)
    g, fus = h["geometry"], h["fuselage"]
    ixx, iyy, izz = h["inertia_slug_ft2"]
    payload = h["gross_weight_lb"] - h["empty_weight_lb"]
    cg = geo.cg_in

    gear = []
    for i, st in enumerate(g["gear_stations_in"]):
        for side, y in (("left", -g["gear_half_track_in"]), ("right", g["gear_half_track_in"])):
            name = f"gear_{'fwd' if i == 0 else 'aft'}_{side}"
            gear.append(f"""    <contact type="BOGEY" name="{name}"> <!-- geometry.gear_stations_in, gear_half_track_in, gear_waterline_in -->
{_xyz((st, y, g['gear_waterline_in']), '      ')}
      <static_friction>0.8</static_friction> <dynamic_friction>0.5</dynamic_friction> <rolling_friction>0.02</rolling_friction>
      <spring_coeff unit="LBS/FT">{g['gear_spring_lb_ft']:.1f}</spring_coeff> <!-- geometry.gear_spring_lb_ft -->
      <damping_coeff unit="LBS/FT/SEC">{g['gear_damping_lb_s_ft']:.1f}</damping_coeff> <!-- geometry.gear_damping_lb_s_ft -->
      <max_steer unit="DEG">0</max_steer> <brake_group>NONE</brake_group> <retractable>0</retractable>
    </contact>
""")

    rotor_forces = []
    for tag, hub in (("fwd", geo.fwd_hub_in), ("aft", geo.aft_hub_in)):
        for axis, d in (("x", (1, 0, 0)), ("y", (0, 1, 0)), ("z", (0, 0, 1))):
            rotor_forces.append(f"""    <force name="rotor_{tag}_{axis}" frame="BODY"> <!-- the {tag} rotor's body-{axis} force at its hub -->
      <function><property>ch47/rotor-{tag}/f{axis}-lbs</property></function>
{_xyz(hub)}
      <direction><x>{d[0]}</x><y>{d[1]}</y><z>{d[2]}</z></direction>
    </force>
""")
    hooks = []
    for name, p, key in ((HOOK_FORCE_NAMES[0], geo.fwd_hook_in, "fwd_hook_station_in"),
                         (HOOK_FORCE_NAMES[1], geo.aft_hook_in, "aft_hook_station_in")):
        hooks.append(f"""    <!-- cargo hook ({key}, geometry.hook_waterline_in); the coupling writes magnitude and the
         unit direction x/y/z (body axes) each step; location-y-in moves with the ACH -->
    <force name="{name}" frame="BODY">
{_xyz(p)}
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </force>
""")

    aero = {ax: _op("product", _v(-0.5 * fus[f"drag_area_{ax}_ft2"]), _p("atmosphere/rho-slugs_ft3"),
                    _p("velocities/vt-fps"), _p(f"velocities/{vel}-aero-fps")) for ax, vel in zip("xyz", "uvw")}

    return f"""<?xml version="1.0"?>
<!-- GENERATED by conex_jsb/host/aircraft.py from conex_jsb/presets/ch47.toml ([host.ch47]); do not edit.
     Each number names its preset key; the provenance (paper/public/estimate) is the comment beside
     that key in the preset. Structural frame: inches, x aft, y right, z up. -->
<fdm_config name="{AIRCRAFT_NAME}" version="2.0" release="ALPHA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">
{fileheader("CH-47-like tandem-rotor helicopter host for the slung CONEX load",
            "Rotors: quasi-static blade-element/momentum model in JSBSim functions (docs/host.md).",
            "Every number comes from conex_jsb/presets/ch47.toml, with its provenance there.")}
  <metrics>
    <wingarea unit="FT2">{math.pi * h['rotor_radius_ft'] ** 2:.4f}</wingarea> <!-- one rotor disk (rotor_radius_ft); reference only -->
    <wingspan unit="FT">{2 * h['rotor_radius_ft']:.4f}</wingspan> <!-- rotor diameter; reference only -->
    <chord unit="FT">{h['rotor_chord_ft']:.4f}</chord> <!-- rotor_chord_ft; reference only -->
    <htailarea unit="FT2">0</htailarea> <htailarm unit="FT">0</htailarm>
    <vtailarea unit="FT2">0</vtailarea> <vtailarm unit="FT">0</vtailarm>
    <location name="AERORP" unit="IN"><x>{cg[0]:.4f}</x><y>0</y><z>{cg[2]:.4f}</z></location> <!-- fuselage drag acts at the c.g. (cg_station_in, geometry.cg_waterline_in) -->
    <location name="EYEPOINT" unit="IN"><x>{cg[0]:.4f}</x><y>0</y><z>{cg[2]:.4f}</z></location>
    <location name="VRP" unit="IN"><x>{cg[0]:.4f}</x><y>0</y><z>{cg[2]:.4f}</z></location> <!-- the reference point is the c.g. -->
  </metrics>

  <mass_balance>
    <ixx unit="SLUG*FT2">{ixx:.1f}</ixx> <!-- inertia_slug_ft2[0], about the c.g., gross weight -->
    <iyy unit="SLUG*FT2">{iyy:.1f}</iyy> <!-- inertia_slug_ft2[1] -->
    <izz unit="SLUG*FT2">{izz:.1f}</izz> <!-- inertia_slug_ft2[2] -->
    <ixz unit="SLUG*FT2">0.0</ixz>
    <emptywt unit="LBS">{h['empty_weight_lb']:.1f}</emptywt> <!-- empty_weight_lb -->
    <location name="CG" unit="IN"><x>{cg[0]:.4f}</x><y>0</y><z>{cg[2]:.4f}</z></location> <!-- cg_station_in, geometry.cg_waterline_in -->
    <pointmass name="crew_fuel_payload"> <!-- gross_weight_lb - empty_weight_lb, at the c.g. -->
      <weight unit="LBS">{payload:.1f}</weight>
{_xyz(cg, '      ')}
    </pointmass>
  </mass_balance>

  <ground_reactions>
{''.join(gear)}  </ground_reactions>

  <system file="ch47_autopilot"/>
  <system file="ch47_controls"/>

  <aerodynamics>
{_rotor_functions('fwd', h, geo, -1.0, +1.0)}{_rotor_functions('aft', h, geo, +1.0, -1.0)}
    <!-- fuselage drag, body axes: F_i = -1/2 rho f_i V v_i (fuselage.drag_area_*_ft2) -->
    <axis name="ROLL"/> <!-- no aerodynamic moments (the rotors' come from their hub forces); declares body moment axes -->
    <axis name="X">
      <function name="aero/ch47/fuselage-x-lbs">{aero['x']}</function>
    </axis>
    <axis name="Y">
      <function name="aero/ch47/fuselage-y-lbs">{aero['y']}</function>
    </axis>
    <axis name="Z">
      <function name="aero/ch47/fuselage-z-lbs">{aero['z']}</function>
    </axis>
  </aerodynamics>

  <external_reactions>
{''.join(rotor_forces)}{''.join(hooks)}  </external_reactions>
</fdm_config>
"""


CONTROLS = ("collective", "diff-collective", "lat-cyclic", "diff-lat-cyclic")


def generate_controls(host: Mapping[str, Any] | None = None) -> str:
    """systems/ch47_controls.xml: rotor inputs = trim + autopilot + pilot, clipped to the travel limits;
    the longitudinal cyclic is scheduled with airspeed."""
    h = host_section(host)
    lim, sch = h["limits"], h["schedule"]
    rows = "\n".join(f"              {v:.4f} {c:.4f}" for v, c in zip(sch["airspeed_kt"], sch["long_cyclic_deg"]))
    chans = []
    for c in CONTROLS:
        key = c.replace("-", "_") + "_deg"
        lo, hi = lim[key]
        chans.append(f"""    <channel name="{c}">
      <summer name="fcs/ch47/{c}-sum-deg">
        <input>fcs/ch47/trim/{c}-deg</input>
        <input>ap/ch47/{c}-deg</input>
        <input>fcs/ch47/pilot/{c}-deg</input>
      </summer>
      <pure_gain name="fcs/ch47/{c}-deg"> <!-- limits.{key} -->
        <input>fcs/ch47/{c}-sum-deg</input>
        <gain>1.0</gain>
        <clipto><min>{lo:.4f}</min><max>{hi:.4f}</max></clipto>
      </pure_gain>
    </channel>
""")
    return f"""<?xml version="1.0"?>
<!-- GENERATED by conex_jsb/host/aircraft.py from conex_jsb/presets/ch47.toml; do not edit. -->
<system name="ch47_controls">
{fileheader("CH-47 rotor controls: trim + autopilot + pilot inputs, clipped to the travel limits; "
            "longitudinal cyclic scheduled with airspeed")}{"".join(f'  <property value="0">fcs/ch47/trim/{c}-deg</property>{chr(10)}  <property value="0">fcs/ch47/pilot/{c}-deg</property>{chr(10)}' for c in CONTROLS)}
  <channel name="longitudinal cyclic schedule">
    <fcs_function name="fcs/ch47/long-cyclic-deg"> <!-- schedule.airspeed_kt, schedule.long_cyclic_deg -->
      <function>
        <table>
          <independentVar lookup="row">velocities/vtrue-kts</independentVar>
          <tableData>
{rows}
          </tableData>
        </table>
      </function>
    </fcs_function>
  </channel>
{"".join(chans)}</system>
"""


def _gain(name: str, inp: str, k: float, doc: str, clip: float | None = None) -> str:
    c = f"<clipto><min>{-clip:.6g}</min><max>{clip:.6g}</max></clipto>" if clip is not None else ""
    return (f'      <pure_gain name="{name}"> <!-- {doc} -->\n        <input>{inp}</input>'
            f"<gain>{k:.6g}</gain>{c}\n      </pure_gain>\n")


def _pid(name: str, inp: str, kp: float, ki: float, doc: str, clip: float | None = None) -> str:
    c = f"<clipto><min>{-clip:.6g}</min><max>{clip:.6g}</max></clipto>" if clip is not None else ""
    return (f'      <pid name="{name}"> <!-- {doc} -->\n        <input>{inp}</input>'
            f"<kp>{kp:.6g}</kp><ki>{ki:.6g}</ki><kd>0</kd>"
            f"<trigger>ap/ch47/integrator-hold</trigger>{c}\n      </pid>\n")


def _summer(name: str, *inputs: str) -> str:
    ins = "".join(f"<input>{i}</input>" for i in inputs)
    return f'      <summer name="{name}">{ins}</summer>\n'


def generate_autopilot(host: Mapping[str, Any] | None = None) -> str:
    """systems/ch47_autopilot.xml: airspeed, altitude and heading hold about the trim (PID components).

    Outputs are increments added to the trim controls (ap/ch47/<control>-deg), multiplied by
    ap/ch47/engage. Set-points: ap/ch47/airspeed-setpoint-kt, altitude-setpoint-ft,
    heading-setpoint-rad; trim attitude: ap/ch47/theta-trim-rad, phi-trim-rad.
    """
    a = host_section(host)["autopilot"]
    r2d = DEG_PER_RAD
    A = "ap/ch47"
    body = []
    # longitudinal: airspeed -> pitch attitude command -> differential collective
    body.append('    <channel name="airspeed and pitch">\n')
    # the integrators are frozen while the autopilot is disengaged (also during trim evaluations)
    body.append(f"""      <fcs_function name="{A}/integrator-hold">
        <function><difference><value>1</value><property>{A}/engage</property></difference></function>
      </fcs_function>
""")
    # signed forward airspeed (body u), so that the loop also holds hover and slow flight
    body.append(_gain(f"{A}/u-kt", "velocities/u-aero-fps", fps_to_kt(1.0), "forward airspeed, kt"))
    body.append(_summer(f"{A}/speed-error-kt", f"{A}/u-kt", f"-{A}/airspeed-setpoint-kt"))
    body.append(_pid(f"{A}/pitch-offset-deg", f"{A}/speed-error-kt", a["speed_to_pitch_deg_per_kt"],
                     a["speed_integral_deg_per_kt_s"], "autopilot.speed_to_pitch_deg_per_kt, speed_integral_deg_per_kt_s",
                     a["pitch_limit_deg"]))
    body.append(_gain(f"{A}/theta-deg", "attitude/theta-rad", r2d, "pitch attitude, deg"))
    body.append(_gain(f"{A}/theta-trim-deg", f"{A}/theta-trim-rad", r2d, "trim pitch, deg"))
    body.append(_summer(f"{A}/pitch-error-deg", f"{A}/theta-deg", f"-{A}/theta-trim-deg", f"-{A}/pitch-offset-deg"))
    body.append(_gain(f"{A}/q-dps", "velocities/q-rad_sec", r2d, "pitch rate, deg/s"))
    body.append(_gain(f"{A}/dcoll-p-deg", f"{A}/pitch-error-deg", a["pitch_to_diff_collective"],
                      "autopilot.pitch_to_diff_collective"))
    body.append(_gain(f"{A}/dcoll-q-deg", f"{A}/q-dps", a["pitch_rate_to_diff_collective_s"],
                      "autopilot.pitch_rate_to_diff_collective_s"))
    body.append(_summer(f"{A}/dcoll-sum-deg", f"{A}/dcoll-p-deg", f"{A}/dcoll-q-deg"))
    body.append('    </channel>\n    <channel name="altitude">\n')
    body.append(_summer(f"{A}/altitude-error-ft", f"{A}/altitude-setpoint-ft", "-position/h-sl-ft"))
    body.append(_pid(f"{A}/coll-h-deg", f"{A}/altitude-error-ft", a["alt_to_collective_deg_per_ft"],
                     a["alt_integral_deg_per_ft_s"], "autopilot.alt_to_collective_deg_per_ft, alt_integral_deg_per_ft_s"))
    body.append(_gain(f"{A}/coll-hdot-deg", "velocities/h-dot-fps", -a["climb_rate_to_collective_deg_s_per_ft"],
                      "autopilot.climb_rate_to_collective_deg_s_per_ft"))
    body.append(_summer(f"{A}/coll-sum-deg", f"{A}/coll-h-deg", f"{A}/coll-hdot-deg"))
    body.append('    </channel>\n    <channel name="roll and side velocity">\n')
    # the side velocity through the air (sideslip): the same as over the ground in still air, and in a steady
    # wind the trimmed crab is held instead of fought
    body.append(_gain(f"{A}/roll-offset-deg", "velocities/v-aero-fps", -a["side_velocity_to_roll_deg_s_per_ft"],
                      "autopilot.side_velocity_to_roll_deg_s_per_ft", a["roll_limit_deg"]))
    body.append(_gain(f"{A}/phi-deg", "attitude/phi-rad", r2d, "roll attitude, deg"))
    body.append(_gain(f"{A}/phi-trim-deg", f"{A}/phi-trim-rad", r2d, "trim roll, deg"))
    body.append(_summer(f"{A}/roll-error-deg", f"{A}/phi-trim-deg", f"{A}/roll-offset-deg", f"-{A}/phi-deg"))
    body.append(_gain(f"{A}/p-dps", "velocities/p-rad_sec", r2d, "roll rate, deg/s"))
    body.append(_gain(f"{A}/lat-p-deg", f"{A}/roll-error-deg", a["roll_to_lat_cyclic"], "autopilot.roll_to_lat_cyclic"))
    body.append(_gain(f"{A}/lat-rate-deg", f"{A}/p-dps", -a["roll_rate_to_lat_cyclic_s"],
                      "autopilot.roll_rate_to_lat_cyclic_s"))
    body.append(_summer(f"{A}/lat-sum-deg", f"{A}/lat-p-deg", f"{A}/lat-rate-deg"))
    body.append('    </channel>\n    <channel name="heading">\n')
    body.append(f"""      <fcs_function name="{A}/heading-error-deg"> <!-- wrapped to -180..180 -->
        <function><product><value>{r2d:.10g}</value><atan2>
          <sin><difference><property>{A}/heading-setpoint-rad</property><property>attitude/psi-rad</property></difference></sin>
          <cos><difference><property>{A}/heading-setpoint-rad</property><property>attitude/psi-rad</property></difference></cos>
        </atan2></product></function>
      </fcs_function>
""")
    body.append(_pid(f"{A}/dlat-psi-deg", f"{A}/heading-error-deg", a["heading_to_diff_lat_cyclic"],
                     a["heading_integral_per_s"], "autopilot.heading_to_diff_lat_cyclic, heading_integral_per_s"))
    body.append(_gain(f"{A}/r-dps", "velocities/r-rad_sec", r2d, "yaw rate, deg/s"))
    body.append(_gain(f"{A}/dlat-r-deg", f"{A}/r-dps", -a["yaw_rate_to_diff_lat_cyclic_s"],
                      "autopilot.yaw_rate_to_diff_lat_cyclic_s"))
    body.append(_summer(f"{A}/dlat-sum-deg", f"{A}/dlat-psi-deg", f"{A}/dlat-r-deg"))
    body.append('    </channel>\n    <channel name="engage">\n')
    for c, src in (("diff-collective", "dcoll"), ("collective", "coll"), ("lat-cyclic", "lat"),
                   ("diff-lat-cyclic", "dlat")):
        body.append(f"""      <fcs_function name="{A}/{c}-deg">
        <function><product><property>{A}/engage</property><property>{A}/{src}-sum-deg</property></product></function>
      </fcs_function>
""")
    body.append("    </channel>\n")
    props = "".join(f'  <property value="0">{A}/{n}</property>\n' for n in
                    ("engage", "airspeed-setpoint-kt", "altitude-setpoint-ft", "heading-setpoint-rad",
                     "theta-trim-rad", "phi-trim-rad"))
    return f"""<?xml version="1.0"?>
<!-- GENERATED by conex_jsb/host/aircraft.py from conex_jsb/presets/ch47.toml ([host.ch47.autopilot]); do not edit.
     Airspeed -> pitch attitude -> differential collective; altitude -> collective; side velocity -> roll
     -> lateral cyclic; heading -> differential lateral cyclic. Outputs are increments about the trim. -->
<system name="ch47_autopilot">
{fileheader("CH-47 autopilot: airspeed, altitude and heading hold about the trim",
            "Gains: [host.ch47.autopilot] of conex_jsb/presets/ch47.toml (tuning choices, not physics).")}{props}{"".join(body)}</system>
"""


def write(directory: Path = XML_PATH.parent, host: Mapping[str, Any] | None = None) -> list[Path]:
    """Write ch47.xml and its systems/ files into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "systems").mkdir(exist_ok=True)
    out = [directory / f"{AIRCRAFT_NAME}.xml", directory / "systems" / "ch47_controls.xml",
           directory / "systems" / "ch47_autopilot.xml"]
    for path, text in zip(out, (generate(host), generate_controls(host), generate_autopilot(host))):
        path.write_text(text, encoding="utf-8")
    return out


if __name__ == "__main__":  # pragma: no cover
    print(write())
    from conex_jsb.host import jsbsim_script      # the JSBSim initialization file and script, from the new files' trim
    print(jsbsim_script.write())
