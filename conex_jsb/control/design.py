"""Design helpers for the ACH on the linear model (python-control). Pure: no I/O.

Conventions. The plant ``P(s) = m / Y_cmd`` is the SISO channel of the linearization (conex_jsb.analysis)
from the hook command to the fed-back angle ``m`` (``phi_rad`` or ``phi_fwd_rad``), actuator lag included.
The compensator ``C(s)`` is eq. (6) and the loop is closed in negative feedback, ``Y_cmd = -C m``, so the
loop transfer function is ``L = C P`` and the closed-loop poles are the roots of ``1 + L = 0`` -- the
convention of a root locus and of ``control.stability_margins``.

The open-loop plant is unstable (the roll-yaw mode), so the loop has several gain and phase crossovers.
We report every crossover, python-control's pick (the smallest margins), and the two gain margins that
bound the stable range of K: ``gain_margin_up_db`` (how much K may grow) and ``gain_margin_down_db``
(how much it may shrink, negative), read from the crossovers and checked against the closed-loop poles.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import control
import numpy as np

from ..config import Config
from .ach import AchSettings, ach_settings, ach_tf

OSCILLATORY_IMAG_RAD_S = 1e-6


def ach_plant(linear_sys: control.StateSpace, measurement: str) -> control.StateSpace:
    """The SISO channel ``y_cmd_ft -> measurement`` of a named linearization."""
    outputs = list(linear_sys.output_labels)
    if measurement not in outputs:
        raise ValueError(f"measurement '{measurement}' is not an output of the linear model; "
                         f"allowed: {', '.join(outputs)}")
    i = outputs.index(measurement)
    j = list(linear_sys.input_labels).index("y_cmd_ft")
    return control.ss(linear_sys.A, linear_sys.B[:, [j]], linear_sys.C[[i], :], linear_sys.D[[i]][:, [j]])


def loop_tf(settings: AchSettings, plant: control.StateSpace) -> control.StateSpace:
    """``L = C P`` (negative feedback)."""
    return control.series(plant, control.ss(ach_tf(settings)))


def closed_loop(settings: AchSettings, plant: control.StateSpace) -> control.StateSpace:
    """Closed loop from an extra hook command to the measurement: ``P / (1 + C P)``."""
    return control.feedback(plant, control.ss(ach_tf(settings)), sign=-1)


def damping(poles: np.ndarray) -> np.ndarray:
    mag = np.abs(poles)
    return np.where(mag > 0, -poles.real / np.where(mag > 0, mag, 1.0), 1.0)


def min_damping(poles: np.ndarray) -> float:
    """Smallest damping ratio among the oscillatory poles (all poles if none oscillates)."""
    osc = poles[np.abs(poles.imag) > OSCILLATORY_IMAG_RAD_S]
    return float(np.min(damping(osc if osc.size else poles)))


def _db(ratio) -> np.ndarray:
    r = np.atleast_1d(np.asarray(ratio, dtype=float))
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(r)


@dataclass
class AchAnalysis:
    """What ``design-ach`` reports for one controller at one airspeed (JSON-able via :meth:`as_dict`)."""

    airspeed_kt: float
    measurement: str
    k_ft_per_rad: float
    zeta: float
    omega_rad_s: float
    gain_margin_db: float            # python-control's pick (smallest |GM| in dB)
    gain_margin_freq_rad_s: float
    phase_margin_deg: float          # python-control's pick (smallest |PM|)
    phase_margin_freq_rad_s: float
    gain_margin_up_db: float         # K may grow by this much before instability (inf if never)
    gain_margin_down_db: float       # K may shrink by this much (negative; -inf if never)
    all_gain_margins_db: list[float]
    all_gain_margin_freqs_rad_s: list[float]
    all_phase_margins_deg: list[float]
    all_phase_margin_freqs_rad_s: list[float]
    stable: bool
    min_damping_ratio: float
    closed_loop_poles: list[tuple[float, float]]     # (real, imag) rad/s
    closed_loop_damping: list[float]
    open_loop_poles: list[tuple[float, float]]
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _pairs(poles: np.ndarray) -> list[tuple[float, float]]:
    order = np.lexsort((poles.imag, -poles.real))
    return [(float(poles[i].real), float(poles[i].imag)) for i in order]


def analyse_ach(settings: AchSettings, plant: control.StateSpace, airspeed_kt: float) -> AchAnalysis:
    """Margins (python-control), closed-loop poles and damping of ``settings`` on ``plant``."""
    loop = loop_tf(settings, plant)
    with np.errstate(over="ignore", invalid="ignore"):  # polynomial evaluation far above the loop's band
        gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(loop, returnall=False)
        gms, pms, _sms, wpcs, wgcs, _ = control.stability_margins(loop, returnall=True)
    gms_db = _db(gms)
    wpcs = np.atleast_1d(np.asarray(wpcs, float))
    keep = wpcs > 1e-9                      # a zero-frequency "crossover" is the static gain, not a margin
    gms_db, wpcs = gms_db[keep], wpcs[keep]
    pms, wgcs = np.atleast_1d(np.asarray(pms, float)), np.atleast_1d(np.asarray(wgcs, float))
    cl = closed_loop(settings, plant).poles()
    stable = bool(np.all(cl.real < 0))
    up = float(np.min(gms_db[gms_db > 0])) if np.any(gms_db > 0) else math.inf
    down = float(np.max(gms_db[gms_db < 0])) if np.any(gms_db < 0) else -math.inf
    notes = []
    if not stable:
        notes.append("the closed loop is unstable: the margins bound nothing")
    return AchAnalysis(
        float(airspeed_kt), settings.measurement, settings.k_ft_per_rad, settings.zeta, settings.omega_rad_s,
        float(_db(gm)[0]), float(wpc), float(pm), float(wgc), up, down,
        [float(v) for v in gms_db], [float(v) for v in wpcs], [float(v) for v in pms], [float(v) for v in wgcs],
        stable, min_damping(cl), _pairs(cl), [float(z) for z in damping(np.array([complex(*p) for p in _pairs(cl)]))],
        _pairs(plant.poles()), notes)


def root_locus(settings: AchSettings, plant: control.StateSpace, gains_ft_per_rad: np.ndarray) -> np.ndarray:
    """Closed-loop poles over K (rows: gains, sorted by real part), zeta and omega as in ``settings``.

    The roots of ``1 + K (C/K) P = 0``, computed in state space (``control.feedback`` per gain): the
    polynomial form (``control.root_locus_map``) loses accuracy at the linear model's order (~27).
    """
    rows = []
    for k in np.asarray(gains_ft_per_rad, float):
        p = closed_loop(settings.with_gains(k, settings.zeta, settings.omega_rad_s), plant).poles()
        rows.append(p[np.argsort(p.real)])
    return np.array(rows)


def design_ach(cfg: Config, airspeed_kt: float, kind: str = "lagged-roll", settings: AchSettings | None = None,
               linear=None) -> AchAnalysis:
    """Linearize at ``airspeed_kt`` (unless ``linear`` is given) and analyse the ACH of ``kind``."""
    from ..load.linearize import linearize
    settings = settings or ach_settings(cfg, kind)
    lm = linear if linear is not None else linearize(cfg, airspeed_kt)
    sys = getattr(lm, "sys", lm)
    return analyse_ach(settings, ach_plant(sys, settings.measurement), airspeed_kt)
