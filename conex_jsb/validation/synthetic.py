"""Synthetic "measured" runs: the project's simulator with a hidden change of the truth (plain config
overrides or array transforms, independent of the effect library), plus coloured (AR(1)) sensor noise.

The command ``y_cmd`` is recorded exactly (no sensor transform, no noise), as a rig records its own output.
The sidecar declares only the baseline. Used by the validation tests and ``bench/bench_validation.py``.

Because the generator knows the truth it also says which channels the hidden change *affects*: it simulates
the declared model noise-free with the same inputs, and a channel is affected when the noise-free difference
truth - declared has an rms at least ``AFFECTED_SNR`` times the rms of the noise added to that channel
(:attr:`SyntheticRun.affected`). One definition for every case, from the truth, not from the tool's output.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from ..config import DEFAULT_LOAD, load_config
from ..runfile import columns_from_internal, write_run
from ..sim.inputs import AirspeedSchedule, HookInput
from ..sim.job import channels_by_quantity
from ..sim.run import simulate_tunnel
from ..units import deg_to_rad, kt_to_fps

# 1-sigma of the coloured noise per quantity, internal units (rad, rad/s, g, lb, ft)
NOISE = {"phi": 0.05, "theta": 0.05, "psi": 0.05, "p": 0.1, "q": 0.1, "r": 0.1,
         "theta_fwd": 0.1, "phi_fwd": 0.1, "theta_rear": 0.1, "phi_rear": 0.1}
NOISE = {k: deg_to_rad(v) for k, v in NOISE.items()}
NOISE.update({"tau_fwd": 0.003, "tau_rear": 0.003, "y_hook_fwd": 0.005, "airspeed": 0.3})
RECORDED = ("airspeed", "y_cmd", "y_hook_fwd", "phi", "theta", "psi", "p", "q", "r", "tau_fwd", "tau_rear",
            "theta_fwd", "phi_fwd", "theta_rear", "phi_rear")
INPUTS = ("airspeed", "y_cmd", "y_hook_fwd")
BASELINE = {"cable.model": "table", "aero.model": "static"}
# a channel is "affected" by the hidden change when the change's noise-free rms is at least this many times the
# rms of the noise on it. A perfect model leaves the noise, so on such a channel the noise floor alone limits the
# attainable NRMS cut to 1 - 1/sqrt(1 + 5^2) = 80 %: a 70 % criterion there measures the tool, not the noise
# (a 70 % cut is unattainable below 1/0.3 = 3.3 before noise is even counted). choice
AFFECTED_SNR = 5.0


@dataclass
class SyntheticRun(os.PathLike):
    """The written run (usable as a path) and what the generator knows about it."""

    path: Path
    effect_rms: dict[str, float] = field(default_factory=dict)   # rms of (truth - declared), noise-free
    noise_rms: dict[str, float] = field(default_factory=dict)    # rms of the noise realisation added

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    @property
    def snr(self) -> dict[str, float]:
        return {q: self.effect_rms[q] / self.noise_rms[q] if self.noise_rms.get(q, 0) > 0 else float("inf")
                for q in self.effect_rms}

    @property
    def affected(self) -> list[str]:
        """Channels where the hidden change stands >= AFFECTED_SNR above the sensor noise."""
        return [q for q, s in self.snr.items() if s >= AFFECTED_SNR]


def coloured_noise(n: int, dt_s: float, sigma: float, corr_time_s: float, rng: np.random.Generator) -> np.ndarray:
    a = np.exp(-dt_s / corr_time_s)
    w = rng.standard_normal(n) * sigma * np.sqrt(1 - a * a)
    out = np.empty(n)
    out[0] = rng.standard_normal() * sigma
    for i in range(1, n):
        out[i] = a * out[i - 1] + w[i]
    return out


def sweep(duration_s: float) -> HookInput:
    return HookInput(kind="sweep", start_s=1.0, amplitude_ft=0.6, sweep_omega_start_rad_s=0.8,
                     sweep_omega_end_rad_s=8.0, sweep_duration_s=duration_s - 2.0)


def _recorded(res, recorded) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    ch = channels_by_quantity(res)
    t = ch.pop("t")
    return t, {k: v for k, v in ch.items() if k in recorded}


def make_run(path: Path, *, truth: Mapping = {}, declared: Mapping = BASELINE, airspeed_kt: float = 40.0,
             duration_s: float = 30.0, hook: HookInput | None = None, sensor: Callable | None = None,
             noise_scale: float = 1.0, corr_time_s: float = 0.15, seed: int = 1, recorded=RECORDED,
             wind: Callable | None = None, airspeed_recorded_scale: float = 1.0) -> SyntheticRun:
    """Write ``path`` (+ sidecar). ``truth`` overrides apply on top of ``declared``; ``sensor(t, ch)`` transforms
    the true outputs into the recorded ones; ``wind(cfg, v_fps, duration, hook)`` replaces the tunnel run."""
    path = Path(path)
    cfg = load_config(DEFAULT_LOAD, overrides={**declared, **truth})
    hook = hook or sweep(duration_s)
    v = kt_to_fps(airspeed_kt)
    res = simulate_tunnel(cfg, AirspeedSchedule(v), duration_s, hook) if wind is None \
        else wind(cfg, v, duration_s, hook)
    t, ch = _recorded(res, recorded)
    ch["airspeed"] = ch["airspeed"] * airspeed_recorded_scale
    # the command is the rig's own output, recorded exactly: no sensor transform, no noise
    cmd = {"y_cmd": ch.pop("y_cmd")} if "y_cmd" in ch else {}
    if sensor is not None:
        ch = sensor(t, ch)
    # the declared model, noise-free, driven by the same command and the recorded (calibrated) airspeed
    cfg_decl = load_config(DEFAULT_LOAD, overrides=dict(declared))
    _, decl = _recorded(simulate_tunnel(cfg_decl, AirspeedSchedule(v * airspeed_recorded_scale), duration_s, hook),
                        recorded)
    effect_rms = {k: float(np.sqrt(np.mean((ch[k] - decl[k]) ** 2))) for k in ch if k not in INPUTS and k in decl}
    rng = np.random.default_rng(seed)
    dt = float(t[1] - t[0])
    noise_rms = {}
    for k in ch:
        e = coloured_noise(t.size, dt, NOISE.get(k, 0.0) * noise_scale, corr_time_s, rng)
        ch[k] = ch[k] + e
        noise_rms[k] = float(np.sqrt(np.mean(e * e)))
    ch.update(cmd)
    cols = {"t_s": t, **columns_from_internal(ch)}
    side = {"run": {"description": "synthetic run", "load": DEFAULT_LOAD, "scale": 1, "airspeed_kt": airspeed_kt}}
    for dotted, value in declared.items():
        sec, _, key = dotted.rpartition(".")
        node = side
        for part in sec.split("."):
            node = node.setdefault(part, {})
        node[key] = value
    write_run(path, cols, side)
    return SyntheticRun(path, effect_rms, {k: noise_rms[k] for k in effect_rms})


def periodic_side_wind(amplitude: float, omega_rad_s: float) -> Callable:
    """A ``wind`` for :func:`make_run`: the tunnel flow direction swings sideways as ``amplitude sin(omega t)``
    (lateral over axial component; like vortex shedding, an effect outside the library)."""

    def run(cfg, v_fps, duration_s, hook):
        from ..load.model import N_OUTPUTS, N_STATES, LoadModel
        from ..sim.integrate import guard_bounds, run_tunnel_chunk
        from ..sim.run import RunResult, initial_state
        model = LoadModel(cfg)
        dt = cfg.sim.dt_s
        n = int(round(duration_s / dt))
        t = np.arange(n + 1) * dt
        y, vs = hook(t), np.full(n + 1, v_fps)
        st, out = np.zeros((n + 1, N_STATES)), np.zeros((n + 1, N_OUTPUTS))
        x = initial_state(model, v_fps)
        guard = guard_bounds(cfg.sim)
        k = 0
        while k < n:
            m = min(5, n - k)
            wind_dir = np.array([-1.0, amplitude * np.sin(omega_rad_s * k * dt), 0.0])
            x, _, _, _ = run_tunnel_chunk(x, k, m, dt, 1, y, vs, wind_dir, model.hooks.r0_e_ft,
                                          model.hooks.lat_axis_e, model.length_ft, model.params, guard, st, out, k)
            k += m
        return RunResult(t, st, out, cfg)

    return run


def external_load(load_fn: Callable) -> Callable:
    """A ``wind`` for :func:`make_run`: the tunnel run with an extra force and moment on the load that the model
    does not hold (an effect outside the library), integrated here by its own classical RK4 loop over the
    kernel's derivative (inputs held over each step, as the project's stepper does).

    ``load_fn(t_s, x) -> (force_l_lb (3,), moment_l_ftlb (3,))`` in load body axes about the c.g.; the rigid
    body's equations are linear in the applied force: u' += F / m, omega' += J^-1 M (paper eqs. 1-2)."""

    def run(cfg, v_fps, duration_s, hook):
        from ..load.model import LoadInputs, LoadModel
        from ..sim.run import RunResult, initial_state
        model = LoadModel(cfg)
        hooks, dt = model.hooks, cfg.sim.dt_s
        t = np.arange(int(round(duration_s / dt)) + 1) * dt
        y, wind, zero_v = hook(t), np.array([-v_fps, 0.0, 0.0]), np.zeros((2, 3))
        st, out = _rk4_with_extra_load(
            initial_state(model, v_fps), t, dt,
            lambda k: LoadInputs(y[k], v_fps, wind, hooks.r0_e_ft, zero_v, hooks.lat_axis_e, model.length_ft),
            model.params, load_fn)
        return RunResult(t, st, out, cfg)

    return run


def _rk4_with_extra_load(x, t_s, dt_s, inputs: Callable, kp, load_fn: Callable) -> tuple[np.ndarray, np.ndarray]:
    """States and outputs (internal units) on the step times ``t_s`` from the state ``x`` at ``t_s[0]``: this
    generator's own classical RK4 loop over the kernel's derivative with the extra force and moment
    ``load_fn(t_s, x) -> (force_l_lb (3,), moment_l_ftlb (3,))`` (load body axes about the c.g.) evaluated at
    every stage's state and time; ``inputs(k)`` (:class:`~conex_jsb.load.model.LoadInputs`) held over step k.
    The rigid body's equations are linear in the applied force: u' += F / m, omega' += J^-1 M (paper eqs. 1-2).
    Its own loop, not the kernel's ``rk4_step_batch``: that holds an external force over the step, this one
    depends on the state."""
    from ..load.model import N_OUTPUTS, LoadForces, system_derivs, system_outputs
    tension, fh = np.empty(4), np.empty((2, 3))

    def f(x, k, u, tau):
        xd = np.zeros_like(x)
        system_derivs(x, tau, u, kp, xd, LoadForces(tension, fh))
        force, moment = load_fn(t_s[k] + tau, x)
        xd[6:9] += np.asarray(force, float) / kp.mass_slug
        xd[0:3] += kp.inertia_inv @ np.asarray(moment, float)
        return xd

    n = t_s.size - 1
    st, out = np.zeros((n + 1, x.size)), np.zeros((n + 1, N_OUTPUTS))
    for k in range(n + 1):
        u = inputs(k)
        system_outputs(x, u, kp, out[k])
        st[k] = x
        if k == n:
            break
        k1 = f(x, k, u, 0.0)
        k2 = f(x + 0.5 * dt_s * k1, k, u, 0.5 * dt_s)
        k3 = f(x + 0.5 * dt_s * k2, k, u, 0.5 * dt_s)
        k4 = f(x + dt_s * k3, k, u, dt_s)
        x = x + (dt_s / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return st, out


# the aircraft's recorded motion, a GPS/INS solution: 1-sigma and correlation time of the velocity and body-rate
# errors (ft/s, rad/s; coloured); the position and attitude errors are their integrals (an inertial solution is
# self-consistent: a position that jitters against its own velocity is no instrument's output). estimate: a
# tactical-grade IMU (angle random walk ~0.1 deg/sqrt(h), ~0.0075 deg/s over 20 Hz) blended with GPS; the
# attitude then wanders by ~0.013 deg and the position by ~0.02 ft over a 20 s record
AIRCRAFT_NOISE = {"velocity": (0.005, 0.5), "rate": (deg_to_rad(0.005), 0.15)}


def flight_run(path: Path, *, airspeed_kt: float = 60.0, duration_s: float = 20.0, start_s: float = 3.0,
               perturb: Mapping[str, float] | None = None, sensor: Callable | None = None,
               noise_scale: float = 1.0, aircraft_noise_scale: float = 1.0, corr_time_s: float = 0.15, seed: int = 1,
               flight=None, load_fn: Callable | None = None,
               rear_hook_declared_offset_b_ft: Sequence[float] | None = None,
               aircraft_bias: Mapping[str, float] | None = None) -> Path:
    """A host flight test as a measured run: the CH-47 with the load flown by ``conex-jsb fly`` (its own
    configuration, the effective one, declared in the sidecar it writes), the record cut to
    [``start_s``, ``start_s + duration_s``] (a record that starts mid-swing, the load's filter states not at
    rest), the channels a flight test records (the tunnel's :data:`RECORDED` plus the aircraft's motion; not
    the load's c.g.), ``sensor(t, ch)`` transforming the load's true outputs, then coloured noise: the load's
    as :func:`make_run`, the aircraft's :data:`AIRCRAFT_NOISE` times ``aircraft_noise_scale``. ``flight``: an
    already flown ``runfile.MeasuredRun`` to cut (else one is flown, ``perturb`` as ``fly``'s). ``load_fn``: an
    extra force and moment on the load (as :func:`external_load`'s): the load's channels are then those of
    :func:`load_under_flown_hooks`. ``rear_hook_declared_offset_b_ft``
    (x, y, z body axes, ft): the sidecar declares the rear hook's station this far from where it was flown (the
    effect ``rear_hook_station`` is then minus this). ``aircraft_bias``: aircraft quantity -> a constant added
    to its recorded column (internal units, e.g. ``{"ac_theta": 0.0035}``: the GPS/INS pitch reads 0.2 deg high;
    recorded = flown + bias + its coloured error). Writes ``path`` and its sidecar."""
    from ..host.flight_job import fly
    from ..runfile import AIRCRAFT_QUANTITIES, read_run
    path = Path(path)
    if flight is None:
        raw = path.with_name(path.stem + "-flown.csv")
        flight = read_run(fly(airspeed_kt, start_s + duration_s + 0.1, raw,
                              perturb=dict(perturb or {"v_fps": 4.0, "r_radps": deg_to_rad(3.0)})))
    t = np.asarray(flight.t_s, float)
    ch = {k: np.asarray(v, float) for k, v in flight.channels.items() if k in RECORDED or k in AIRCRAFT_QUANTITIES}
    if load_fn is not None:
        ch.update(load_under_flown_hooks(flight, load_fn))
    if sensor is not None:   # on the whole flight: a lagging instrument's first recorded samples are of before
        ch.update(sensor(t, {k: v for k, v in ch.items() if k in RECORDED and k not in INPUTS}))
    keep = (t >= start_s - 1e-9) & (t <= start_s + duration_s + 1e-9)
    t = t[keep]
    ch = {k: v[keep] for k, v in ch.items()}
    rng = np.random.default_rng(seed)
    dt = float(t[1] - t[0])
    for k in ch:
        if k == "y_cmd" or k in AIRCRAFT_QUANTITIES:   # the controller's own output is recorded exactly; the
            continue                                    # aircraft's errors follow
        ch[k] = ch[k] + coloured_noise(t.size, dt, NOISE.get(k, 0.0) * noise_scale, corr_time_s, rng)
    for rate, angle, kind in (("vx", "x", "velocity"), ("vy", "y", "velocity"), ("vz", "z", "velocity"),
                              ("p", "phi", "rate"), ("q", "theta", "rate"), ("r", "psi", "rate")):
        sigma, tc = AIRCRAFT_NOISE[kind]
        e = coloured_noise(t.size, dt, sigma * aircraft_noise_scale, tc, rng)
        ch[f"ac_{rate}"] = ch[f"ac_{rate}"] + e
        ch[f"ac_{angle}"] = ch[f"ac_{angle}"] + np.concatenate([[0.0], np.cumsum(0.5 * (e[1:] + e[:-1]) * dt)])
    for q, b in (aircraft_bias or {}).items():
        if q not in AIRCRAFT_QUANTITIES:
            raise ValueError(f"aircraft_bias: '{q}' is not an aircraft quantity; allowed: {', '.join(AIRCRAFT_QUANTITIES)}")
        ch[q] = ch[q] + float(b)
    side = dict(flight.sidecar)
    side["run"] = {**side.get("run", {}), "description": f"host flight from {start_s:g} s, synthetic sensors"}
    if rear_hook_declared_offset_b_ft is not None:
        aircraft = dict(side["aircraft"])
        aircraft["hook_rear_b_ft"] = [float(a + d) for a, d in zip(aircraft["hook_rear_b_ft"],
                                                                   rear_hook_declared_offset_b_ft)]
        side["aircraft"] = aircraft
    write_run(path, {"t_s": t, **columns_from_internal(ch)}, side)
    return path


def load_under_flown_hooks(flight, load_fn: Callable) -> dict[str, np.ndarray]:
    """The load's recorded channels (internal units, on the flight's samples) of the load re-flown under the
    flight's hooks with an extra force and moment ``load_fn(t_s, x) -> (force_l_lb (3,), moment_l_ftlb (3,))``
    on it (load body axes about the c.g.; an effect outside the library): this generator's own classical RK4
    loop over the kernel's derivative, as :func:`external_load`'s, from the load's state at release (the
    record's first sample, filter states at rest), the hooks moving as the recorded aircraft motion moves them
    (interpolated as the flight replay does, ``replay.flight_hooks``), the forward hook driven by the recorded
    command. The aircraft's motion is the flown one (the extra load's reaction on it is not fed back)."""
    from ..load.model import IX, N_STATES, LoadInputs, LoadModel
    from .measured import declared_config, declared_stations
    from .replay import OUTPUT_OF, flight_hooks
    cfg = declared_config(flight)
    model = LoadModel(cfg)
    dt = cfg.sim.dt_s
    t_rec = np.asarray(flight.t_s, float) - float(flight.t_s[0])
    ch = {k: np.asarray(v, float) for k, v in flight.channels.items()}
    t = np.arange(int(round(t_rec[-1] / dt)) + 1) * dt
    hooks = flight_hooks(t_rec, ch, declared_stations(flight, ch), t)
    y = np.interp(t, t_rec, ch["y_cmd" if "y_cmd" in ch else "y_hook_fwd"])
    zero = np.zeros(3)
    x = np.zeros(N_STATES)
    for q, name in {"p": "p_radps", "q": "q_radps", "r": "r_radps", "psi": "psi_rad", "theta": "theta_rad",
                    "phi": "phi_rad", "u": "u_fps", "v": "v_fps", "w": "w_fps", "x": "x_ft", "y": "y_ft",
                    "z": "z_ft", "y_hook_fwd": "y_hook_fwd_ft"}.items():
        x[IX[name]] = ch[q][0]
    _, out = _rk4_with_extra_load(
        x, t, dt, lambda k: LoadInputs(y[k], hooks.airspeed_fps[k], zero, hooks.r_e_ft[k], hooks.v_e_fps[k],
                                       hooks.lat_axis_e[k], model.length_ft),
        model.params, load_fn)
    return {q: np.interp(t_rec, t, out[:, i]) for q, i in OUTPUT_OF.items()
            if q in RECORDED and q not in ("airspeed", "y_cmd") and q in ch}
