"""The controllers a run can fly, in the order they step: one line per controller module (each declares its
``SPEC``, a sim.stages.ControllerSpec). Everything that lists controllers derives from :data:`CONTROLLERS`;
:class:`ControllerSet` picks those that fly in a run."""

from __future__ import annotations

from importlib import import_module

from ..config import Config, ConfigError
from ..sim.stages import Stages

CONTROLLER_MODULES = (
    "ach",
    "cable_length",
    "yaw_damper",
)

CONTROLLERS = tuple(import_module(f"{__package__}.{m}").SPEC for m in CONTROLLER_MODULES)
BY_KEY = {s.key: s for s in CONTROLLERS}


class ControllerSet:
    """Which controllers fly, in the registry's order (:data:`CONTROLLERS`): ``ControllerSet(ach=...,
    cable_length=...)``, each keyword a controller's key and its settings (None: it does not fly). Settings
    only; the blocks are built fresh for each run (``stages``). Every settings object builds its block with
    ``make_block(dt_s, cfg)``."""

    def __init__(self, **settings):
        unknown = sorted(set(settings) - set(BY_KEY))
        if unknown:
            raise ConfigError(f"controller {unknown[0]!r} is unknown; allowed: {', '.join(BY_KEY)}")
        self._settings = {s.key: settings[s.key] for s in CONTROLLERS if settings.get(s.key) is not None}

    def get(self, key: str):
        """The settings of the controller ``key``, or None when it does not fly."""
        return self._settings.get(key)

    def items(self):
        """(ControllerSpec, settings) of each controller that flies, in stepping order."""
        return [(BY_KEY[k], v) for k, v in self._settings.items()]

    def __bool__(self) -> bool:
        return bool(self._settings)

    def __eq__(self, other) -> bool:
        return isinstance(other, ControllerSet) and self._settings == other._settings

    def __repr__(self) -> str:
        return f"ControllerSet({', '.join(f'{k}={v!r}' for k, v in self._settings.items())})"

    def describe(self) -> dict:
        return {k: _settings_dict(s) for k, s in self._settings.items()}

    def blocks(self, dt_s: float, cfg: Config) -> list:
        """Fresh controller blocks for a run of step ``dt_s``, in stepping order."""
        return [s.make_block(dt_s, cfg) for s in self._settings.values()]

    def stages(self, dt_s: float, cfg: Config):
        """The closed-loop driver's stages (sim/stages.py) of fresh blocks, with their parameters."""
        return Stages(self.blocks(dt_s, cfg))


def _settings_dict(s) -> dict:
    if hasattr(s, "describe"):
        return s.describe()
    return {k: v for k, v in s.__dict__.items() if v is not None}
