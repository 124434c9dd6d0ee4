"""The air a flight flies in: a steady wind, JSBSim's own turbulence and a discrete 1-cosine gust; the load
flies in the same air as the aircraft.

The settings are the configuration's ``[air]`` section (values, bounds and provenance in presets/air.toml), so
``fly``, ``sweep`` and study files set them alike (``--wind`` ..., or ``air.*`` keys) and every flight's sidecar
records them with the rest of its configuration.

The aircraft: the steady wind is set in JSBSim's initial conditions before the trim (the trim flies the
commanded airspeed through the air, conex_jsb.host.trim); the turbulence (``atmosphere/turb-type`` 3, JSBSim's
"Milspec", or 4, "Tustin": the Dryden spectrum of MIL-F-8785C / MIL-HDBK-1797, intensity from the wind at
20 ft below 1000 ft above ground, from the probability-of-exceedance curve ``severity`` above 2000 ft) is
switched on once the trim is done, seeded (``atmosphere/randomseed``), and the gust (JSBSim's
``atmosphere/cosine-gust``, local NED) starts at its time of flight.

The load: JSBSim computes the wind at the aircraft's c.g. only, as a time series along its flight path. The
air is taken as frozen (Taylor): the gust field moves with the steady wind, so the air the load meets at time
``t`` passed the aircraft's c.g. ``tau`` earlier, ``tau = ((r_cg - r_load) . v_air) / |v_air|^2`` (E frame;
``v_air`` the aircraft's velocity through the air mass, the steady wind's), the distance the air travels from the c.g. to the load along
the flight path over the airspeed; the load's lateral and vertical offset from the path (the load is ~20 ft
below the hooks) does not change what it meets. The load's wind is the steady wind plus the aircraft's gust
``tau`` earlier (linear between JSBSim's steps), set before each load step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from ..errors import ConfigError
from ..frames import air_velocity_ned
from ..load.model import IX
from .air_options import TURBULENCE_TYPES, air_overrides
from .properties import ecef_to_ned
from ..schema import NONNEGATIVE, Field, Range, check
from ..units import deg_to_rad, kt_to_fps, rad_to_deg

GUST_FRAME_NED = 3                    # JSBSim's cosine-gust frame: 1 body, 2 wind, 3 local NED
TRANSPORT_DELAY_MAX_S = 2.0           # choice: the load's delay behind the c.g. is capped here (hover: no path)
NED = ("north", "east", "down")


@dataclass(frozen=True)
class AirSettings:
    """The ``[air]`` section, checked (presets/air.toml says what each setting is)."""

    wind_speed_kt: float
    wind_from_deg: float
    turbulence: str
    turbulence_wind_at_20ft_kt: float
    turbulence_severity: int
    seed: int
    gust_speed_kt: float
    gust_from_deg: float
    gust_from_above_deg: float
    gust_start_s: float
    gust_rise_s: float
    gust_hold_s: float

    @staticmethod
    def from_config(cfg) -> "AirSettings":
        """The settings of ``cfg`` (a Config); one that is out of its bounds raises ConfigError naming it."""
        sec = cfg.section("air")
        bound = lambda key: Field("number", range=Range(0.0, float(sec[key])), note="kt")
        checks = {"wind_speed_kt": bound("wind_speed_max_kt"), "gust_speed_kt": bound("gust_speed_max_kt"),
                  "turbulence_wind_at_20ft_kt": bound("turbulence_wind_at_20ft_max_kt"),
                  "turbulence": Field("str", choices=tuple(TURBULENCE_TYPES)),
                  "turbulence_severity": Field("int", range=Range(0 if sec["turbulence"] == "none" else 1, 7)),
                  "seed": Field("int", range=Range(0, 2 ** 31 - 1)),
                  "gust_rise_s": Field("number", range=Range(0.0, math.inf, lo_inclusive=False), note="s")}
        out = {}
        for f in fields(AirSettings):
            field = checks.get(f.name, Field("number", range=NONNEGATIVE if f.name.endswith("_s") else Range(-360.0, 360.0)))
            out[f.name] = check(f"air.{f.name}", sec[f.name], field)
        return AirSettings(**out)

    @property
    def still(self) -> bool:
        """No wind, no turbulence, no gust: the flight as it was flown before the air existed."""
        return self.wind_speed_kt == 0.0 and not self.turbulent and self.gust_speed_kt == 0.0

    @property
    def turbulent(self) -> bool:
        return self.turbulence != "none"

    @property
    def gust_end_s(self) -> float:
        """When the 1-cosine gust has died out (rise, hold, decay), s of flight."""
        return self.gust_start_s + 2.0 * self.gust_rise_s + self.gust_hold_s

    def wind_ned_fps(self) -> np.ndarray:
        """The steady wind's velocity (the air's, NED, ft/s)."""
        return air_velocity_ned(kt_to_fps(self.wind_speed_kt), deg_to_rad(self.wind_from_deg))

    def gust_ned_fps(self) -> np.ndarray:
        """The gust's peak velocity (the air's, NED, ft/s)."""
        return air_velocity_ned(kt_to_fps(self.gust_speed_kt), deg_to_rad(self.gust_from_deg),
                                deg_to_rad(self.gust_from_above_deg))

    def check_flight(self, duration_s: float, where: str = "air") -> None:
        """A gust must die out within the flight: ConfigError naming it otherwise."""
        if self.gust_speed_kt > 0.0 and self.gust_end_s > duration_s:
            raise ConfigError(f"{where}: the gust (start {self.gust_start_s:g} s, rise {self.gust_rise_s:g} s, hold "
                              f"{self.gust_hold_s:g} s, decay {self.gust_rise_s:g} s) ends at {self.gust_end_s:g} s, "
                              f"after the flight's {duration_s:g} s; allowed: a gust that ends within the flight")


def set_steady_wind(fdm, air: AirSettings) -> None:
    """The steady wind into JSBSim's initial conditions (before the trim: ``run_ic`` copies them into the
    atmosphere, and the trim adds them to the velocity over the ground)."""
    w = air.wind_ned_fps()
    fdm.set("ic_wind_speed_fps", float(np.linalg.norm(w)))
    if np.any(w):
        fdm.set("ic_wind_to_deg", rad_to_deg(math.atan2(w[1], w[0])) % 360.0)   # after the speed: JSBSim turns it


# what the air reads from JSBSim every step, in this order (_air_step's layout)
AIR_RAW = ("total_wind_north_fps", "total_wind_east_fps", "total_wind_down_fps", "ecef_x_ft", "ecef_y_ft",
           "ecef_z_ft", "v_ecef_x_fps", "v_ecef_y_fps", "v_ecef_z_fps", "lat_geod_rad", "lon_rad")


@njit(cache=True)
def _air_step(raw, wind_ned, r0_ecef, T_ne, r_load_e, history, head, count, dt_s, max_delay_s, gust_out,
              load_gust_out, load_wind_e_out):
    """One step of the air (compiled: a step of the coupled flight costs ~0.25 ms): the aircraft's gust (JSBSim's
    total wind less the steady, NED) into ``history[head]``, the load's delay behind the c.g. along the path
    through the air (module doc; capped by ``max_delay_s`` and the ``count`` steps recorded), the aircraft's gust
    that long ago (linear between the steps) and the load's wind in E. Returns the delay, s."""
    R_en = T_ne @ ecef_to_ned(raw[9], raw[10]).T
    n = history.shape[0]
    for i in range(3):
        gust_out[i] = raw[i] - wind_ned[i]
        history[head, i] = gust_out[i]
    r_e = T_ne @ (raw[3:6] - r0_ecef)
    v_air = T_ne @ raw[6:9] - R_en @ wind_ned    # through the air mass, which carries the frozen gust field
    v2 = v_air @ v_air
    tau = (r_e - r_load_e) @ v_air / v2 if v2 > 0.0 else 0.0
    tau = min(max(tau, 0.0), (count - 1) * dt_s, max_delay_s)
    back = tau / dt_s
    k = int(math.floor(back))
    frac = back - k
    a, b = history[(head - k) % n], history[(head - k - 1) % n]
    for i in range(3):
        load_gust_out[i] = a[i] if frac == 0.0 else (1.0 - frac) * a[i] + frac * b[i]
    w = R_en @ (wind_ned + load_gust_out)
    for i in range(3):
        load_wind_e_out[i] = w[i]
    return tau


class FlightAir:
    """The air of one flight after the trim: JSBSim's turbulence on and seeded, the gust pending, and the load's
    wind following the aircraft's (see the module doc). :meth:`update` before each coupled step."""

    def __init__(self, fdm, load, air: AirSettings):
        self.fdm, self.load, self.air = fdm, load, air
        self.dt_s = fdm.dt_s
        self.wind_ned_fps = air.wind_ned_fps()
        if air.turbulent:
            fdm.set("random_seed", air.seed)
            fdm.set("turb_type", TURBULENCE_TYPES[air.turbulence])
            fdm.set("turb_wind_at_20ft_fps", kt_to_fps(air.turbulence_wind_at_20ft_kt))
            fdm.set("turb_severity", air.turbulence_severity)
        else:
            fdm.set("turb_type", 0)
        self._gust_pending = air.gust_speed_kt > 0.0
        self._getters = [n.get_double_value for n in fdm.logical_nodes(AIR_RAW)]
        self._raw = np.empty(len(AIR_RAW))
        self._r0_ecef, self._T_ne = (np.ascontiguousarray(a, dtype=float) for a in fdm.origin())
        n = int(math.ceil(TRANSPORT_DELAY_MAX_S / self.dt_s)) + 2
        self._history = np.zeros((n, 3))   # the aircraft's gust at the last n steps, newest at _head
        self._head, self._count = -1, 0
        self._t_last = math.nan
        self.gust_ned_fps = np.zeros(3)        # at the aircraft's c.g. now (JSBSim's total wind less the steady)
        self.load_gust_ned_fps = np.zeros(3)   # what the load flies in now (the aircraft's, delay_s earlier)
        self._load_wind_e = load.wind_e_fps   # the coupled step's own buffer: the kernel writes the wind into it
        self._load_position = slice(IX["x_ft"], IX["z_ft"] + 1)
        self.delay_s = 0.0

    def update(self, t_s: float) -> None:
        """The air at flight time ``t_s`` (once per time): start the gust when due, record the aircraft's gust,
        and set the load's wind for the coming step."""
        if t_s == self._t_last:
            return
        self._t_last = t_s
        if self._gust_pending and t_s >= self.air.gust_start_s - 0.5 * self.dt_s:
            self._start_gust()
        raw = self._raw
        raw[:] = [g() for g in self._getters]
        n = self._history.shape[0]
        self._head = (self._head + 1) % n
        self._count = min(self._count + 1, n)
        self.delay_s = _air_step(raw, self.wind_ned_fps, self._r0_ecef, self._T_ne, self.load.x[self._load_position],
                                 self._history, self._head, self._count, self.dt_s, TRANSPORT_DELAY_MAX_S,
                                 self.gust_ned_fps, self.load_gust_ned_fps, self._load_wind_e)

    def _start_gust(self) -> None:
        air, fdm = self.air, self.fdm
        g = air.gust_ned_fps()
        fdm.set("gust_rise_s", air.gust_rise_s)
        fdm.set("gust_hold_s", air.gust_hold_s)
        fdm.set("gust_decay_s", air.gust_rise_s)
        fdm.set("gust_speed_fps", float(np.linalg.norm(g)))
        fdm.set("gust_frame", GUST_FRAME_NED)
        for name, c in zip(("gust_dir_x", "gust_dir_y", "gust_dir_z"), g / np.linalg.norm(g)):
            fdm.set(name, float(c))
        fdm.set("gust_start", 1.0)
        self._gust_pending = False

    def columns(self, t_s: float) -> dict[str, float]:
        """What a flight record carries of the air at flight time ``t_s`` (:meth:`update` for it first): the
        aircraft's air data (a boom's angle of attack and sideslip; its airspeed is the record's
        ``ac_airspeed_kt``) and, named as truth, the gust velocities at the aircraft's c.g. and at the load (NED,
        ft/s) and the load's delay behind the c.g."""
        self.update(t_s)
        return air_data(self.fdm) | truth_columns(self.gust_ned_fps, self.load_gust_ned_fps, self.delay_s)


def air_data(fdm) -> dict[str, float]:
    """The aircraft's angle of attack and sideslip (deg) as a boom measures them."""
    return {"ac_alpha_deg": rad_to_deg(fdm.get("alpha_rad")), "ac_beta_deg": rad_to_deg(fdm.get("beta_rad"))}


def truth_columns(gust_ned_fps, load_gust_ned_fps, delay_s: float) -> dict[str, float]:
    out = {f"truth_gust_{a}_fps": float(v) for a, v in zip(NED, gust_ned_fps)}
    out.update({f"truth_load_gust_{a}_fps": float(v) for a, v in zip(NED, load_gust_ned_fps)})
    out["truth_load_gust_delay_s"] = float(delay_s)
    return out


def still_columns(fdm) -> dict[str, float]:
    """:meth:`FlightAir.columns` of a flight in still air."""
    return air_data(fdm) | truth_columns(np.zeros(3), np.zeros(3), 0.0)


def flight_air(fdm, load, cfg) -> FlightAir | None:
    """The air of a flight trimmed with ``load`` (None in still air: nothing changes)."""
    air = AirSettings.from_config(cfg)
    return None if air.still else FlightAir(fdm, load, air)


def with_air(cfg, args):
    """``cfg`` with the air options of ``args`` applied and checked (ConfigError naming a bad one)."""
    over = air_overrides(args)
    if not over:
        return cfg
    cfg = cfg.replace(over)
    AirSettings.from_config(cfg)
    return cfg
