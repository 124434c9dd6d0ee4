"""The clearance file's own error and its uncertain inputs: what both its reader (spec.py) and the reader of a
validation report's effects (report_effects.py) build."""

from __future__ import annotations

from dataclasses import dataclass

from ..schema import INF
from ..study.spec import StudyError


class ClearanceError(StudyError):
    """A clearance file is malformed: the message names the key, the value and what is allowed."""


@dataclass(frozen=True)
class Uncertain:
    """One uncertain input: a study key (``source`` "spec", its distribution as given) or a fitted effect's
    parameter from a validation report (``source`` "report": normal, its mean and 1-sigma, jointly with the
    report's other effects)."""

    key: str
    dist: dict
    provenance: str
    source: str = "spec"
    bounds: tuple[float, float] = (-INF, INF)
