"""The cable-length controller (CLC) as a stage of a run: the paper's Fig. 22 PI on the hook force difference,
commanding the rear cables' unstretched length (the block: control/blocks.py CableLengthController), its
signals, its ground-station parameters and its command-line option. Settings: ``[controllers.cable_length]``
(presets/defaults.toml, controllers.toml)."""

from __future__ import annotations

from .stage import REAR_LENGTH
from .settings import CABLE_LENGTH_BOUNDS, cable_length_settings
from .stage import ControllerSpec, Param, Signal

COMMAND = "clc_length_rear_ft"       # the rear cables' commanded unstretched length, ft
ON = "clc_on"

PARAMS = (
    Param("CLC_KP", "clc", "kp", CABLE_LENGTH_BOUNDS["kp"], "ft/force unit"),
    Param("CLC_KI", "clc", "ki", CABLE_LENGTH_BOUNDS["ki"], "ft/(force unit s)"),
    Param("CLC_TAU", "clc", "lowpass_tau_s", CABLE_LENGTH_BOUNDS["lowpass_tau_s"], "s"),
    Param("CLC_RATE", "clc", "length_rate_limit_ft_s", CABLE_LENGTH_BOUNDS["length_rate_limit_ft_s"], "ft/s"),
)


def add_args(g, flight: bool) -> None:
    g.add_argument("--cable-length-control", action="store_true",
                   help="rear cable-length PI controller (paper Fig. 22) in the loop")


def from_args(args, cfg):
    if not getattr(args, "cable_length_control", False):
        return None
    return cable_length_settings(cfg, args.clc_on, args.clc_off)


SPEC = ControllerSpec(
    key="cable_length", prefix="clc", label="cable-length controller", mode="cable length",
    title="cable-length controller (CLC)", output=REAR_LENGTH, measurements=("tau_fwd_g", "tau_rear_g"),
    command=Signal(COMMAND, "Rear cables' unstretched length the cable-length controller commands, ft."),
    on=Signal(ON, "1 when the cable-length controller is engaged."),
    params=PARAMS, settings=cable_length_settings, flag="--cable-length-control", add_args=add_args,
    from_args=from_args)
