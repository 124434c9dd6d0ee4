"""The one module that knows JSBSim property names and their units.

Everything else in conex_jsb talks to JSBSim through :class:`Fdm` and the logical names of
:data:`PROPERTIES` (units in the names, e.g. ``u_b_fps``). Every write checks that the property exists
in the loaded aircraft first and raises :class:`PropertyError` naming it otherwise.

Frames: JSBSim body axes B (x fwd, y right, z down, origin at the c.g.); JSBSim's structural frame
(inches, x aft, y right, z up) only for external-force locations; the inertial frame E of docs/model.md
is the local NED frame, fixed to the Earth, at the point where the aircraft was when the coupling was
attached (:meth:`Fdm.set_origin`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import jsbsim
import numpy as np
from numba import njit

from conex_jsb.errors import ExpectedFailure
from conex_jsb.frames import dcm_l_to_e
from conex_jsb.units import in_to_ft

PROJECT_ROOT = Path(__file__).resolve().parents[2]
# the project's JSBSim aircraft folder: the copy a wheel (or ``pip install .``) carries inside the package
# (setup.py copies the top-level aircraft/ there), else the checkout's top-level aircraft/ (editable install)
_PACKAGED_AIRCRAFT = Path(__file__).resolve().parents[1] / "aircraft"
AIRCRAFT_PATH = _PACKAGED_AIRCRAFT if _PACKAGED_AIRCRAFT.is_dir() else PROJECT_ROOT / "aircraft"


class PropertyError(ExpectedFailure, KeyError):
    """A JSBSim property is missing from the loaded aircraft, or a value for it is invalid."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly
        return str(self.args[0])


# logical name -> (JSBSim property, unit). The unit is JSBSim's and is also the logical name's suffix.
PROPERTIES: dict[str, tuple[str, str]] = {
    # state, body axes
    "u_b_fps": ("velocities/u-fps", "ft/s"),
    "v_b_fps": ("velocities/v-fps", "ft/s"),
    "w_b_fps": ("velocities/w-fps", "ft/s"),
    "p_b_radps": ("velocities/p-rad_sec", "rad/s"),
    "q_b_radps": ("velocities/q-rad_sec", "rad/s"),
    "r_b_radps": ("velocities/r-rad_sec", "rad/s"),
    "phi_rad": ("attitude/phi-rad", "rad"),
    "theta_rad": ("attitude/theta-rad", "rad"),
    "psi_rad": ("attitude/psi-rad", "rad"),
    "vtrue_kt": ("velocities/vtrue-kts", "kt"),
    "h_sl_ft": ("position/h-sl-ft", "ft"),
    "lat_geod_rad": ("position/lat-geod-rad", "rad"),
    "lon_rad": ("position/long-gc-rad", "rad"),
    "ecef_x_ft": ("position/ecef-x-ft", "ft"),
    "ecef_y_ft": ("position/ecef-y-ft", "ft"),
    "ecef_z_ft": ("position/ecef-z-ft", "ft"),
    "v_ecef_x_fps": ("velocities/ecef-x-fps", "ft/s"),
    "v_ecef_y_fps": ("velocities/ecef-y-fps", "ft/s"),
    "v_ecef_z_fps": ("velocities/ecef-z-fps", "ft/s"),
    "v_north_fps": ("velocities/v-north-fps", "ft/s"),
    "v_east_fps": ("velocities/v-east-fps", "ft/s"),
    "v_down_fps": ("velocities/v-down-fps", "ft/s"),
    "gamma_rad": ("flight-path/gamma-rad", "rad"),
    # accelerations (body axes, relative to the Earth as JSBSim integrates them)
    "udot_fps2": ("accelerations/udot-ft_sec2", "ft/s^2"),
    "vdot_fps2": ("accelerations/vdot-ft_sec2", "ft/s^2"),
    "wdot_fps2": ("accelerations/wdot-ft_sec2", "ft/s^2"),
    "pdot_radps2": ("accelerations/pdot-rad_sec2", "rad/s^2"),
    "qdot_radps2": ("accelerations/qdot-rad_sec2", "rad/s^2"),
    "rdot_radps2": ("accelerations/rdot-rad_sec2", "rad/s^2"),
    # body forces and moments
    "F_ext_x_b_lb": ("forces/fbx-external-lbs", "lb"),
    "F_ext_y_b_lb": ("forces/fby-external-lbs", "lb"),
    "F_ext_z_b_lb": ("forces/fbz-external-lbs", "lb"),
    "M_ext_l_b_lbft": ("moments/l-external-lbsft", "lb ft"),
    "M_ext_m_b_lbft": ("moments/m-external-lbsft", "lb ft"),
    "M_ext_n_b_lbft": ("moments/n-external-lbsft", "lb ft"),
    "weight_lb": ("inertia/weight-lbs", "lb"),
    "cg_x_in": ("inertia/cg-x-in", "in"),
    "cg_y_in": ("inertia/cg-y-in", "in"),
    "cg_z_in": ("inertia/cg-z-in", "in"),
    "sim_time_s": ("simulation/sim-time-sec", "s"),
    # initial conditions
    "ic_u_b_fps": ("ic/u-fps", "ft/s"),
    "ic_v_b_fps": ("ic/v-fps", "ft/s"),
    "ic_w_b_fps": ("ic/w-fps", "ft/s"),
    "ic_p_b_radps": ("ic/p-rad_sec", "rad/s"),
    "ic_q_b_radps": ("ic/q-rad_sec", "rad/s"),
    "ic_r_b_radps": ("ic/r-rad_sec", "rad/s"),
    "ic_phi_rad": ("ic/phi-rad", "rad"),
    "ic_theta_rad": ("ic/theta-rad", "rad"),
    "ic_psi_rad": ("ic/psi-true-rad", "rad"),
    "ic_h_sl_ft": ("ic/h-sl-ft", "ft"),
    "ic_terrain_ft": ("ic/terrain-elevation-ft", "ft"),
    "ic_lat_geod_deg": ("ic/lat-geod-deg", "deg"),
    "ic_lon_deg": ("ic/long-gc-deg", "deg"),
    "ic_vc_kt": ("ic/vc-kts", "kt"),
    "ic_gamma_deg": ("ic/gamma-deg", "deg"),
    # any aircraft with engines: -1 sets all running
    "engines_running": ("propulsion/set-running", "-"),
    # flaps of the shipped fixed-wing aircraft (JSBSim's conventional FCS name)
    "flap_cmd_norm": ("fcs/flap-cmd-norm", "-"),
    # the CH-47 host's rotor controls (aircraft/ch47/systems/ch47_controls.xml)
    "trim_collective_deg": ("fcs/ch47/trim/collective-deg", "deg"),
    "trim_diff_collective_deg": ("fcs/ch47/trim/diff-collective-deg", "deg"),
    "trim_lat_cyclic_deg": ("fcs/ch47/trim/lat-cyclic-deg", "deg"),
    "trim_diff_lat_cyclic_deg": ("fcs/ch47/trim/diff-lat-cyclic-deg", "deg"),
    "collective_deg": ("fcs/ch47/collective-deg", "deg"),
    "diff_collective_deg": ("fcs/ch47/diff-collective-deg", "deg"),
    "lat_cyclic_deg": ("fcs/ch47/lat-cyclic-deg", "deg"),
    "diff_lat_cyclic_deg": ("fcs/ch47/diff-lat-cyclic-deg", "deg"),
    "long_cyclic_deg": ("fcs/ch47/long-cyclic-deg", "deg"),
    "pilot_collective_deg": ("fcs/ch47/pilot/collective-deg", "deg"),
    "pilot_diff_collective_deg": ("fcs/ch47/pilot/diff-collective-deg", "deg"),
    "pilot_lat_cyclic_deg": ("fcs/ch47/pilot/lat-cyclic-deg", "deg"),
    "pilot_diff_lat_cyclic_deg": ("fcs/ch47/pilot/diff-lat-cyclic-deg", "deg"),
    "thrust_fwd_lb": ("ch47/rotor-fwd/thrust-lbs", "lb"),
    "thrust_aft_lb": ("ch47/rotor-aft/thrust-lbs", "lb"),
    # autopilot (aircraft/ch47/systems/ch47_autopilot.xml)
    "ap_engage": ("ap/ch47/engage", "-"),
    "ap_airspeed_kt": ("ap/ch47/airspeed-setpoint-kt", "kt"),
    "ap_altitude_ft": ("ap/ch47/altitude-setpoint-ft", "ft"),
    "ap_heading_rad": ("ap/ch47/heading-setpoint-rad", "rad"),
    "ap_theta_trim_rad": ("ap/ch47/theta-trim-rad", "rad"),
    "ap_phi_trim_rad": ("ap/ch47/phi-trim-rad", "rad"),
    # the air (conex_jsb.host.air): the aircraft's air data, JSBSim's winds (NED, the velocity of the air)
    "u_aero_b_fps": ("velocities/u-aero-fps", "ft/s"),
    "alpha_rad": ("aero/alpha-rad", "rad"),
    "beta_rad": ("aero/beta-rad", "rad"),
    "ic_wind_speed_fps": ("ic/vw-mag-fps", "ft/s"),
    "ic_wind_to_deg": ("ic/vw-dir-deg", "deg"),          # the direction the wind blows towards
    "ic_wind_north_fps": ("ic/vw-north-fps", "ft/s"),
    "ic_wind_east_fps": ("ic/vw-east-fps", "ft/s"),
    "ic_wind_down_fps": ("ic/vw-down-fps", "ft/s"),
    "wind_north_fps": ("atmosphere/wind-north-fps", "ft/s"),
    "wind_east_fps": ("atmosphere/wind-east-fps", "ft/s"),
    "wind_down_fps": ("atmosphere/wind-down-fps", "ft/s"),
    "total_wind_north_fps": ("atmosphere/total-wind-north-fps", "ft/s"),   # steady + gusts + turbulence
    "total_wind_east_fps": ("atmosphere/total-wind-east-fps", "ft/s"),
    "total_wind_down_fps": ("atmosphere/total-wind-down-fps", "ft/s"),
    "turb_type": ("atmosphere/turb-type", "-"),
    "turb_wind_at_20ft_fps": ("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", "ft/s"),
    "turb_severity": ("atmosphere/turbulence/milspec/severity", "-"),
    "random_seed": ("atmosphere/randomseed", "-"),
    "gust_rise_s": ("atmosphere/cosine-gust/startup-duration-sec", "s"),
    "gust_hold_s": ("atmosphere/cosine-gust/steady-duration-sec", "s"),
    "gust_decay_s": ("atmosphere/cosine-gust/end-duration-sec", "s"),
    "gust_speed_fps": ("atmosphere/cosine-gust/magnitude-ft_sec", "ft/s"),
    "gust_frame": ("atmosphere/cosine-gust/frame", "-"),                   # 1 body, 2 wind, 3 local NED
    "gust_dir_x": ("atmosphere/cosine-gust/X-velocity-ft_sec", "-"),
    "gust_dir_y": ("atmosphere/cosine-gust/Y-velocity-ft_sec", "-"),
    "gust_dir_z": ("atmosphere/cosine-gust/Z-velocity-ft_sec", "-"),
    "gust_start": ("atmosphere/cosine-gust/start", "-"),
}

# the airframe state the coupling reads every step, in this order (conex_jsb.host.coupling's kernel layout)
AIRFRAME_RAW = ("ecef_x_ft", "ecef_y_ft", "ecef_z_ft", "v_ecef_x_fps", "v_ecef_y_fps", "v_ecef_z_fps",
                "lat_geod_rad", "lon_rad", "phi_rad", "theta_rad", "psi_rad", "p_b_radps", "q_b_radps",
                "r_b_radps", "cg_x_in", "cg_y_in", "cg_z_in")

TRIM_CONTROLS = ("trim_collective_deg", "trim_diff_collective_deg", "trim_lat_cyclic_deg",
                 "trim_diff_lat_cyclic_deg")


def hook_properties(force_name: str) -> dict[str, str]:
    """JSBSim properties of one ``<external_reactions>`` force named ``force_name`` (frame BODY).

    JSBSim applies ``magnitude * (x, y, z)`` in lb at ``location-{x,y,z}-in`` (structural frame).
    """
    base = f"external_reactions/{force_name}"
    return {"magnitude_lb": f"{base}/magnitude", "dir_x": f"{base}/x", "dir_y": f"{base}/y",
            "dir_z": f"{base}/z", "x_in": f"{base}/location-x-in", "y_in": f"{base}/location-y-in",
            "z_in": f"{base}/location-z-in"}


@njit(cache=True)
def ecef_to_ned(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Rotation matrix taking ECEF vectors to the local NED frame at geodetic latitude and longitude (rad)."""
    sl, cl, so, co = math.sin(lat_rad), math.cos(lat_rad), math.sin(lon_rad), math.cos(lon_rad)
    t = np.empty((3, 3))        # element by element: a nested-list np.array allocates lists in compiled code
    t[0, 0], t[0, 1], t[0, 2] = -sl * co, -sl * so, cl
    t[1, 0], t[1, 1], t[1, 2] = -so, co, 0.0
    t[2, 0], t[2, 1], t[2, 2] = -cl * co, -cl * so, -sl
    return t


@dataclass
class AirframeState:
    """The airframe's state in the inertial frame E (local NED at the origin)."""

    r_e_ft: np.ndarray        # c.g. position in E
    v_e_fps: np.ndarray       # c.g. velocity relative to the Earth, in E
    R_eb: np.ndarray          # body -> E rotation
    omega_b_radps: np.ndarray  # body rate relative to the Earth, body axes
    cg_struct_in: np.ndarray  # c.g. in the structural frame


class Fdm:
    """A JSBSim FGFDMExec with a checked property interface (logical names of :data:`PROPERTIES`)."""

    def __init__(self, exec_: jsbsim.FGFDMExec):
        self.exec = exec_
        self._pm = exec_.get_property_manager()
        self._origin: tuple[np.ndarray, np.ndarray] | None = None

    # --- construction ---------------------------------------------------------------------------------
    @classmethod
    def load(cls, aircraft: str = "ch47", aircraft_path: Path | str | None = None, dt_s: float = 1.0 / 120.0,
             root_dir: Path | str | None = None, engine_path: Path | str | None = None,
             systems_path: Path | str | None = None) -> "Fdm":
        """Load an aircraft. ``aircraft_path=None`` uses this project's aircraft/ folder; pass
        ``"jsbsim"`` for the aircraft shipped inside the jsbsim package. ``engine_path``/``systems_path``
        default to the aircraft's own ``Engines``/``systems`` folders."""
        if not (0.0 < dt_s <= 0.1):
            raise PropertyError(f"dt_s = {dt_s!r} is out of range; allowed: 0 < dt_s <= 0.1 s")
        jsbsim.FGJSBBase().debug_lvl = 0
        if aircraft_path == "jsbsim":
            ex = jsbsim.FGFDMExec(None)
        else:
            ex = jsbsim.FGFDMExec(str(root_dir or AIRCRAFT_PATH.parent), None)
            ap = Path(aircraft_path) if aircraft_path is not None else AIRCRAFT_PATH
            ex.set_aircraft_path(str(ap))
            ex.set_systems_path(str(systems_path or ap / aircraft / "systems"))
            ex.set_engine_path(str(engine_path or ap / aircraft / "Engines"))
        ex.set_debug_level(0)
        if not ex.load_model(aircraft):
            raise PropertyError(f"JSBSim could not load aircraft '{aircraft}' from "
                                f"'{aircraft_path or AIRCRAFT_PATH}'")
        ex.set_dt(dt_s)
        return cls(ex)

    # --- checked access -------------------------------------------------------------------------------
    def has(self, prop: str) -> bool:
        return self._pm.hasNode(prop)

    def _prop(self, name: str) -> str:
        try:
            return PROPERTIES[name][0]
        except KeyError:
            raise PropertyError(f"logical property '{name}' is unknown; known: {', '.join(PROPERTIES)}") from None

    def require(self, props: Iterable[str]) -> None:
        missing = [p for p in props if not self.has(p)]
        if missing:
            raise PropertyError(f"JSBSim property(ies) {', '.join(repr(m) for m in missing)} do not exist in "
                                f"aircraft '{self.exec.get_model_name()}'")

    def get(self, name: str) -> float:
        return float(self.exec.get_property_value(self._prop(name)))

    def set(self, name: str, value: float) -> None:
        self.set_raw(self._prop(name), value)

    def _checked(self, prop: str) -> str:
        if not self.has(prop):
            raise PropertyError(f"JSBSim property '{prop}' does not exist in aircraft '{self.exec.get_model_name()}'")
        return prop

    def set_raw(self, prop: str, value: float) -> None:
        self._checked(prop)
        value = float(value)
        if not math.isfinite(value):
            raise PropertyError(f"value {value!r} for JSBSim property '{prop}' is not finite")
        self.exec.set_property_value(prop, value)

    def get_raw(self, prop: str) -> float:
        return float(self.exec.get_property_value(self._checked(prop)))

    def vector(self, *names: str) -> np.ndarray:
        """The values of logical properties ``names``, as an array."""
        return np.array([self.get(n) for n in names])

    # --- bound access for the per-step hot path --------------------------------------------------------
    def nodes(self, props: Iterable[str]) -> list:
        """JSBSim property nodes of raw property names, checked to exist now (reads and writes through a node
        then cost ~0.2 us instead of a name lookup per call)."""
        props = list(props)
        self.require(props)
        return [self._pm.get_node(p) for p in props]

    def logical_nodes(self, names: Iterable[str]) -> list:
        return self.nodes(self._prop(n) for n in names)

    # --- stepping -------------------------------------------------------------------------------------
    def run_ic(self) -> None:
        if not self.exec.run_ic():
            raise RuntimeError("JSBSim run_ic() failed")

    def run(self) -> None:
        if not self.exec.run():
            raise RuntimeError("JSBSim run() returned false")

    def jsbsim_trim(self, mode: int = 1) -> None:
        """JSBSim's own trim (mode 1: full longitudinal, for fixed-wing aircraft in steady flight)."""
        try:
            self.exec.do_trim(mode)
        except Exception as err:  # jsbsim raises its TrimFailureException as a plain RuntimeError/Exception
            raise PropertyError(f"JSBSim trim (mode {mode}) of '{self.exec.get_model_name()}' failed: {err}") from None

    @property
    def dt_s(self) -> float:
        return float(self.exec.get_delta_t())

    # --- composite reads ------------------------------------------------------------------------------
    def accelerations(self) -> np.ndarray:
        """(udot, vdot, wdot) ft/s^2 and (pdot, qdot, rdot) rad/s^2, body axes."""
        return self.vector("udot_fps2", "vdot_fps2", "wdot_fps2", "pdot_radps2", "qdot_radps2", "rdot_radps2")

    def external_body_force_moment(self) -> tuple[np.ndarray, np.ndarray]:
        """JSBSim's external force (lb) and moment (lb ft) about the c.g., body axes."""
        return (self.vector("F_ext_x_b_lb", "F_ext_y_b_lb", "F_ext_z_b_lb"),
                self.vector("M_ext_l_b_lbft", "M_ext_m_b_lbft", "M_ext_n_b_lbft"))

    def set_origin(self) -> tuple[np.ndarray, np.ndarray]:
        """Fix the inertial frame E: the local NED frame at the aircraft's present position. Returns its
        origin (ECEF, ft) and the rotation ECEF -> E."""
        self._origin = (self.vector("ecef_x_ft", "ecef_y_ft", "ecef_z_ft"), ecef_to_ned(self.get("lat_geod_rad"), self.get("lon_rad")))
        return self._origin

    def origin(self) -> tuple[np.ndarray, np.ndarray]:
        """E's origin (ECEF, ft) and the rotation ECEF -> E (:meth:`set_origin`; fixed here if not yet)."""
        if self._origin is None:
            self.set_origin()
        return self._origin

    def airframe_state(self) -> AirframeState:
        if self._origin is None:
            self.set_origin()
        r0, T_ne = self._origin
        r_ecef = self.vector("ecef_x_ft", "ecef_y_ft", "ecef_z_ft")
        v_ecef = self.vector("v_ecef_x_fps", "v_ecef_y_fps", "v_ecef_z_fps")
        # body -> local NED here, local NED here -> ECEF, ECEF -> E
        T_loc = ecef_to_ned(self.get("lat_geod_rad"), self.get("lon_rad"))
        R_nb = dcm_l_to_e(self.get("psi_rad"), self.get("theta_rad"), self.get("phi_rad"))  # same 3-2-1 rotation, B -> NED
        R_eb = T_ne @ T_loc.T @ R_nb
        return AirframeState(
            r_e_ft=T_ne @ (r_ecef - r0), v_e_fps=T_ne @ v_ecef, R_eb=R_eb,
            omega_b_radps=self.vector("p_b_radps", "q_b_radps", "r_b_radps"),
            cg_struct_in=self.vector("cg_x_in", "cg_y_in", "cg_z_in"))


class HookForce:
    """One cargo hook declared as a BODY-frame ``<external_reactions>`` force of any aircraft."""

    def __init__(self, fdm: Fdm, force_name: str):
        self.fdm, self.name = fdm, force_name
        self.props = hook_properties(force_name)
        fdm.require(self.props.values())

    def location_struct_in(self) -> np.ndarray:
        return np.array([self.fdm.get_raw(self.props[k]) for k in ("x_in", "y_in", "z_in")])

    def set_location_y_in(self, y_in: float) -> None:
        self.fdm.set_raw(self.props["y_in"], y_in)

    def set_force_b_lb(self, F_b_lb: Iterable[float]) -> None:
        """Apply a body-axis force (lb) at the hook: JSBSim's magnitude times a unit direction."""
        F = np.asarray(list(F_b_lb), dtype=float)
        if F.shape != (3,) or not np.all(np.isfinite(F)):
            raise PropertyError(f"hook '{self.name}': F_b_lb = {F!r} must be 3 finite numbers (lb)")
        mag = float(np.linalg.norm(F))
        d = F / mag if mag > 0.0 else np.array([0.0, 0.0, 1.0])
        self.fdm.set_raw(self.props["magnitude_lb"], mag)
        for k, v in zip(("dir_x", "dir_y", "dir_z"), d):
            self.fdm.set_raw(self.props[k], v)

    def nodes(self, *keys: str) -> list:
        """Property nodes of ``keys`` of :func:`hook_properties` (e.g. ``"magnitude_lb"``, ``"y_in"``)."""
        return self.fdm.nodes(self.props[k] for k in keys)

    def position_b_ft(self, cg_struct_in: np.ndarray) -> np.ndarray:
        """The hook relative to the c.g. in body axes (ft)."""
        d = self.location_struct_in() - cg_struct_in
        return in_to_ft(np.array([-d[0], d[1], -d[2]]))
