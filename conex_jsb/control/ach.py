"""The active cargo hook (ACH) as a stage of a run: the paper's eq. (6) lagged feedback on the forward hook's
lateral position (the block: LaggedFeedbackACH, or ScheduledACH with a gain schedule designed per airspeed by
control/schedule.py), its signals, its ground-station parameters and its command-line option. The gains are
``[controllers.ach_lagged_roll]``, ``[controllers.ach_cable_angle]`` (presets/defaults.toml, controllers.toml)
and the flight's ``[controllers.ach_flight]``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from ..config import Config, ConfigError
from ..schema import NONNEGATIVE, Field, check_table, error
from ..units import fps_to_kt
from .lti import DiscreteLTI, lagged_feedback_tf
from .settings import DESIGN_FIELDS, Bounds, check_times, checked_section
from ..sim.stages import HOOK_LATERAL, SWITCH, ControllerSpec, Param, Signal, SwitchedBlock, clip, rate_limited

ACH_KINDS = {"lagged-roll": "ach_lagged_roll", "cable-angle": "ach_cable_angle"}
ACH_BOUNDS = {
    "k_ft_per_rad": Bounds(-1e4, 1e4),
    "zeta": Bounds(0.0, 10.0, lo_inclusive=False),
    "omega_rad_s": Bounds(0.0, 1e3, lo_inclusive=False),
    "washout_rad_s": Bounds(0.0, 1e3, lo_inclusive=False),
    "travel_limit_ft": Bounds(0.0, 100.0, lo_inclusive=False),
    "rate_limit_ft_s": Bounds(0.0, 1e3, lo_inclusive=False),
}
ACH_FIELDS = {**{k: Field("number", range=b) for k, b in ACH_BOUNDS.items()},
              "measurement": Field("str"), "on_s": Field("number", range=NONNEGATIVE)}
GAIN_NAMES = ("k_ft_per_rad", "zeta", "omega_rad_s")      # eq. (6)'s K, zeta, omega


@dataclass(frozen=True)
class AchSettings:
    """Eq. (6), ``Y_cmd / dm = K w^2 s / ((s + w_wo)(s^2 + 2 zeta w s + w^2))``, with hook limits and on/off times.

    ``measurement`` is the output fed back (``phi_rad`` for the lagged-roll ACH, ``phi_fwd_rad`` for the
    cable-angle ACH); ``k_ft_per_rad`` may be negative (the sign is part of the design).
    """

    name: str
    k_ft_per_rad: float
    zeta: float
    omega_rad_s: float
    washout_rad_s: float
    travel_limit_ft: float
    rate_limit_ft_s: float
    measurement: str
    on_s: float
    off_s: float | None = None     # None: flies to the end of the run

    def __post_init__(self):
        s = self.name
        checked_section(s, self.__dict__, ACH_FIELDS)
        from ..load.model import OUTPUT_NAMES  # on use: registering the CLI's options needs no numba
        if self.measurement not in OUTPUT_NAMES or not self.measurement.endswith("_rad"):
            raise error(f"controllers.{s}.measurement", self.measurement, "is not an angle output",
                        ", ".join(n for n in OUTPUT_NAMES if n.endswith("_rad")))
        check_times(s, self.on_s, self.off_s)

    def make_block(self, dt_s: float, cfg: Config):
        return LaggedFeedbackACH(self, dt_s)

    def with_gains(self, k_ft_per_rad: float, zeta: float, omega_rad_s: float) -> "AchSettings":
        return replace(self, k_ft_per_rad=float(k_ft_per_rad), zeta=float(zeta), omega_rad_s=float(omega_rad_s))


def ach_settings(cfg: Config, kind: str = "lagged-roll", on_s: float | None = None,
                 off_s: float | None = None) -> AchSettings:
    """The ACH of ``kind`` ('lagged-roll' or 'cable-angle') from ``cfg``; ``on_s`` overrides the config's."""
    if kind not in ACH_KINDS:
        raise ConfigError(f"ACH kind '{kind}' is unknown; allowed: {', '.join(ACH_KINDS)}")
    sec = ACH_KINDS[kind]
    v = checked_section(sec, cfg.section(f"controllers.{sec}"), ACH_FIELDS)
    if on_s is not None:
        v["on_s"] = float(on_s)
    return AchSettings(sec, **v, off_s=off_s)


def ach_tf(s: AchSettings):
    return lagged_feedback_tf(s.k_ft_per_rad, s.zeta, s.omega_rad_s, s.washout_rad_s)



COMMAND = "ach_y_cmd_ft"      # the ACH's lateral hook command, ft (added to the open-loop input)
ON = "ach_on"
FLIGHT = "flight"             # the gain schedule designed on the coupled aircraft + load ([controllers.ach_flight])

PARAMS = (
    Param("ACH_K", "ach", "k_ft_per_rad", ACH_BOUNDS["k_ft_per_rad"], "ft/rad"),
    Param("ACH_ZETA", "ach", "zeta", ACH_BOUNDS["zeta"], "-"),
    Param("ACH_OMEGA", "ach", "omega_rad_s", ACH_BOUNDS["omega_rad_s"], "rad/s"),
    Param("ACH_WASHOUT", "ach", "washout_rad_s", ACH_BOUNDS["washout_rad_s"], "rad/s"),
    Param("ACH_TRAVEL", "ach", "travel_limit_ft", ACH_BOUNDS["travel_limit_ft"], "ft"),
    Param("ACH_RATE", "ach", "rate_limit_ft_s", ACH_BOUNDS["rate_limit_ft_s"], "ft/s"),
    # a gain-scheduled ACH only: 1 its gains follow the schedule; a set of ACH_K/ZETA/OMEGA makes it 0 (they hold)
    Param("ACH_SCHED", "ach", "follow_schedule", SWITCH, "0/1"),
)


def add_args(g, flight: bool) -> None:
    """``--ach [KIND]``; ``flight``: the run flies the aircraft, so ``--ach`` alone means the flight schedule."""
    if flight:
        g.add_argument("--ach", nargs="?", const=FLIGHT, choices=(FLIGHT,) + tuple(ACH_KINDS), default=None,
                       metavar="KIND",
                       help="active cargo hook in the loop; alone: the gain schedule designed on the coupled "
                            "aircraft and load ([controllers.ach_flight]); 'lagged-roll' (paper eq. 6) or "
                            "'cable-angle': the fixed gains of the config's [controllers.ach_*]")
    else:
        g.add_argument("--ach", choices=tuple(ACH_KINDS), default=None,
                       help="active cargo hook in the loop: lagged roll-angle (paper eq. 6) or lagged cable-angle "
                            "feedback; gains from the config's [controllers.ach_*]")


def settings(cfg, on_s: float | None = None, off_s: float | None = None):
    """The paper's lagged-roll ACH of the configuration (``[controllers.ach_lagged_roll]``)."""
    return ach_settings(cfg, "lagged-roll", on_s, off_s)


def from_args(args, cfg):
    kind = getattr(args, "ach", None)
    if not kind:
        return None
    if kind == FLIGHT:
        return flight_schedule_settings(cfg, args.ach_on, args.ach_off)
    return ach_settings(cfg, kind, args.ach_on, args.ach_off)


SPEC = ControllerSpec(
    key="ach", prefix="ach", label="ACH", mode="ACH", title="active cargo hook (ACH)", output=HOOK_LATERAL,
    measurements=("phi_rad", "phi_fwd_rad", "airspeed_fps"),
    command=Signal(COMMAND, "ACH lateral hook command, ft."), on=Signal(ON, "1 when the ACH is engaged."),
    params=PARAMS, settings=settings, flag="--ach KIND", add_args=add_args, from_args=from_args)


class LaggedFeedbackACH(SwitchedBlock):
    """The active cargo hook: ``Y_cmd = -C(s) m``, ``C`` eq. (6), ``m`` = ``settings.measurement``.

    Negative feedback, as the paper's root locus and margins (``1 + C P = 0``) imply; with docs/model.md's signs
    (Y positive right, phi positive right side down) the paper's ``K = +23.3 ft/rad`` is stabilising.
    Switch-on is bumpless: the filter starts at rest under the current measurement (the washout then
    outputs zero). Off, the command returns to zero at the rate limit. The travel limit clips the filter's
    output; eq. (6) has no integrator (its wash-out zero cancels the slow pole's low-frequency gain), so
    its state is a bounded function of the measurement alone and needs no anti-windup: the command
    leaves the limit as soon as the filtered measurement does (tests/control check it).
    """

    command_name = "y_cmd_ft"
    spec = SPEC

    def __init__(self, settings: AchSettings, dt_s: float):
        self.settings = settings
        self.filter = DiscreteLTI(ach_tf(settings), dt_s)
        self.y_cmd_ft = 0.0
        self._last = {"u": 0.0, "raw": 0.0}

    def retune(self, settings: AchSettings) -> None:
        """New gains or limits from the next step on. The filter is re-discretized; its state is kept when
        the new realisation has the same dynamics (``A``, ``B``: a change of ``K`` only scales ``C``, ``D``),
        else it restarts at rest under the last measurement (the command then moves at the rate limit)."""
        new = DiscreteLTI(ach_tf(settings), self.filter.dt_s)
        same = new.a.shape == self.filter.a.shape and np.allclose(new.a, self.filter.a, rtol=1e-12, atol=0.0) \
            and np.allclose(new.b, self.filter.b, rtol=1e-12, atol=0.0)
        if same:
            new.x = self.filter.x.copy()
        elif self._on:
            new.reset_steady(self._last["u"])
        self.settings, self.filter = settings, new

    def reset(self) -> None:
        self.y_cmd_ft, self._on = 0.0, False
        self.filter.x[:] = 0.0

    def step(self, dt_s: float, measurements: Mapping[str, float]) -> float:
        s = self.settings
        if abs(dt_s - self.filter.dt_s) > 1e-12 * max(1.0, dt_s):
            self.filter, self._on = DiscreteLTI(self.filter.tf_c, dt_s), False  # re-discretize at the new rate
        u = float(measurements[s.measurement])
        on = self._switch(float(measurements["t_s"]))
        raw = 0.0
        if on:
            if not self._on:
                self.filter.reset_steady(u)
            raw = -self.filter.output(u)
            self.filter.x = self.filter.next_state(u)
            target = clip(raw, -s.travel_limit_ft, s.travel_limit_ft)
        else:
            target = 0.0
        self._on = on
        self.y_cmd_ft = rate_limited(self.y_cmd_ft, target, s.rate_limit_ft_s, dt_s)
        self._last = {"u": u, "raw": raw}
        return self.y_cmd_ft

    def signals(self) -> dict[str, float]:
        unit = self.settings.measurement.rpartition("_")[2]
        return {f"ach_input_{unit}": self._last["u"], "ach_y_raw_ft": self._last["raw"],
                COMMAND: self.y_cmd_ft}


# ------------------------------------------------------------------------------------------------------
# The gain-scheduled ACH (designs per airspeed: control/schedule.py; the flight's: [controllers.ach_flight])
# ------------------------------------------------------------------------------------------------------
@dataclass
class GainSchedule:
    """Designs per airspeed, and the paper's fixed gains evaluated on the same plants: each anything with
    ``k_ft_per_rad``, ``zeta``, ``omega_rad_s`` (control/schedule.py's Evaluation, or a stored :class:`Gains`)."""

    measurement: str
    airspeeds_kt: list[float]
    designs: list
    fixed: list
    notes: list[str] = field(default_factory=list)

    def gains_at(self, airspeed_kt: float) -> tuple[float, float, float]:
        """(K, zeta, omega) interpolated linearly in airspeed (held beyond the ends)."""
        k, z, w = (float(np.interp(airspeed_kt, self.airspeeds_kt, [getattr(d, n) for d in self.designs]))
                   for n in GAIN_NAMES)
        return k, z, w

    def table(self) -> list[dict]:
        return [{"airspeed_kt": v, "paper_min_damping": f.min_damping_ratio, "paper_stable": f.stable,
                 "schedule_min_damping": d.min_damping_ratio, "schedule_feasible": d.feasible,
                 "k_ft_per_rad": d.k_ft_per_rad, "zeta": d.zeta, "omega_rad_s": d.omega_rad_s,
                 "min_abs_phase_margin_deg": d.min_abs_phase_margin_deg}
                for v, f, d in zip(self.airspeeds_kt, self.fixed, self.designs)]


@dataclass(frozen=True)
class ScheduledAchSettings:
    """An ACH whose (K, zeta, omega) follow ``schedule`` with the measured airspeed; the rest of ``base``."""

    base: AchSettings
    schedule: GainSchedule

    def describe(self) -> dict:
        d = {k: v for k, v in self.base.__dict__.items() if v is not None and k not in GAIN_NAMES}
        d["scheduled"] = True
        d["airspeeds_kt"] = list(self.schedule.airspeeds_kt)
        d.update({n: [getattr(e, n) for e in self.schedule.designs] for n in GAIN_NAMES})
        return d

    def make_block(self, dt_s: float, cfg: Config) -> "ScheduledACH":
        return ScheduledACH(self, dt_s)


class ScheduledACH(LaggedFeedbackACH):
    """The lagged-feedback ACH with gains interpolated at the measured airspeed. The filter is
    re-discretized when the airspeed has moved by ``resolution_kt`` since the last design point used;
    its state (the same canonical realisation) carries over, so the command stays continuous. Gains a ground
    station sets (``retune``) hold, overriding the schedule, until ``follow_schedule`` is set again."""

    def __init__(self, settings: ScheduledAchSettings, dt_s: float, resolution_kt: float = 1.0):
        self.scheduled = settings
        self.resolution_kt = resolution_kt
        self._v_kt: float | None = None
        self.follow_schedule = True
        super().__init__(settings.base, dt_s)

    def retune(self, settings: AchSettings) -> None:
        if (settings.k_ft_per_rad, settings.zeta, settings.omega_rad_s) != (
                self.settings.k_ft_per_rad, self.settings.zeta, self.settings.omega_rad_s):
            self.follow_schedule = False
        super().retune(settings)

    def step(self, dt_s, measurements):
        v = float(fps_to_kt(measurements["airspeed_fps"]))
        if not self.follow_schedule:
            self._v_kt = None                          # followed again: the schedule's gains at once
        elif self._v_kt is None or abs(v - self._v_kt) >= self.resolution_kt:
            k, z, w = self.scheduled.schedule.gains_at(v)
            self.settings = self.settings.with_gains(k, z, w)     # other settings as a ground station left them
            x = self.filter.x.copy()
            self.filter = DiscreteLTI(lagged_feedback_tf(k, z, w, self.settings.washout_rad_s), dt_s)
            self.filter.x = x
            self._v_kt = v
        return super().step(dt_s, measurements)


# ------------------------------------------------------------------------------------------------------
# The flight schedule stored in the configuration ([controllers.ach_flight])
# ------------------------------------------------------------------------------------------------------
FLIGHT_SECTION = "ach_flight"


@dataclass(frozen=True)
class Gains:
    """One breakpoint of a stored schedule (what ScheduledACH and describe() read of an Evaluation)."""

    k_ft_per_rad: float
    zeta: float
    omega_rad_s: float


def flight_schedule(cfg: Config) -> GainSchedule:
    """The gain schedule designed on the coupled aircraft + load (``[controllers.ach_flight]``): eq. (6) gains
    per airspeed, each checked against a single ACH's range, at strictly increasing airspeeds."""
    where = f"controllers.{FLIGHT_SECTION}"
    sec = cfg.section(where)
    head = {"structure": Field("str", choices=tuple(ACH_KINDS), required=True),
            "airspeeds_kt": DESIGN_FIELDS["airspeeds_kt"]}
    v = check_table(where, {k: sec[k] for k in head if k in sec}, head)
    speeds = v["airspeeds_kt"]
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise error(f"{where}.airspeeds_kt", speeds, "must be at least 2 strictly increasing airspeeds",
                    head["airspeeds_kt"].allowed())
    gains = {n: Field("list", item=ACH_FIELDS[n], length=len(speeds), required=True) for n in GAIN_NAMES}
    cols = check_table(where, {k: sec[k] for k in gains if k in sec}, gains)
    designs = [Gains(*g) for g in zip(*(cols[n] for n in GAIN_NAMES))]
    measurement = ach_settings(cfg, v["structure"]).measurement
    return GainSchedule(measurement, speeds, designs, [], [f"structure {v['structure']}: eq. (6) on {measurement}"])


def flight_schedule_settings(cfg: Config, on_s: float | None = None, off_s: float | None = None
                             ) -> ScheduledAchSettings:
    """The flight ACH: ``[controllers.ach_flight]``'s schedule on the structure and limits of its ``structure``
    ACH (``[controllers.ach_lagged_roll]``: measurement, wash-out, travel and rate limits, on-time)."""
    sched = flight_schedule(cfg)
    kind = cfg.section(f"controllers.{FLIGHT_SECTION}")["structure"]
    base = ach_settings(cfg, kind, on_s, off_s)
    k, z, w = sched.gains_at(sched.airspeeds_kt[0])
    return ScheduledAchSettings(base.with_gains(k, z, w), sched)
