"""Pick-and-place, evaluated: the records the closed-loop trials write (thesis chapter 6,
Figs. 6.8, 6.10, 6.11, Table 6.1); :mod:`pipeline.tasks.place.report` draws and writes them.

Errors are those of the object against its demonstrated pose: translation in the plane (mm),
the full rotation error modulo the shape's symmetries and, for an object on the demonstrated
face, the yaw error (degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PlaceTrial:
    """One pick-and-place towards one demonstrated object."""

    scenario: str
    mode: str
    """``"default"`` (N proposals, merge NN) or ``"separated"`` (N = 1)."""
    grasp_attempts: int
    placed: bool
    """The demonstrated object was grasped and placed."""
    translation_error_mm: float | None = None
    rotation_error_deg: float | None = None
    same_face: bool | None = None
    """The object rests on the demonstrated face
    (:func:`sim_collect.tasks.place.errors.resting_face_error`)."""
    yaw_error_deg: float | None = None
    """The yaw error of an object on the demonstrated face, else NaN."""
    wrong_object_grasps: int = 0
    controller_ms: list[float] = field(default_factory=list)
    oracle: OracleTrial | None = None
    """The ground truth's pick-and-place on the same scene (the cell's ceiling), or None."""


@dataclass
class OracleTrial:
    """The oracle's pick-and-place towards the same goal from the same scene
    (:meth:`sim_collect.tasks.place.trials.PlaceCell.oracle_pick_and_place`), with the fields of
    :class:`PlaceTrial`."""

    grasp_attempts: int = 0
    placed: bool = False
    translation_error_mm: float | None = None
    rotation_error_deg: float | None = None
    same_face: bool | None = None
    yaw_error_deg: float | None = None
    wrong_object_grasps: int = 0


@dataclass
class SelectionTrial:
    """One goal image with several candidates: was the demonstrated object picked (Fig. 6.10)?"""

    mode: str
    """``"default"``, or ``"template_matching"`` (baseline)."""
    correct: bool
    grasp_attempts: int = 0


@dataclass
class MultiStepTrial:
    """Several objects placed one after another towards one goal image (Fig. 6.11)."""

    objects: int
    attempts: int
    placed: int
    translation_errors_mm: list[float]
    rotation_errors_deg: list[float]


@dataclass
class InsertionTrial:
    """One insertion into a pocket of its shape (Table 6.1)."""

    shape: str
    mode: str
    clutter: int
    inserted: bool
    grasp_attempts: int
    translation_error_mm: float | None = None


@dataclass
class PlaceEvaluation:
    """Every experiment of one evaluation; ``example`` holds one decision's images for the
    Fig. 6.6 heatmaps."""

    placements: list[PlaceTrial]
    selections: list[SelectionTrial]
    multi_step: list[MultiStepTrial]
    insertions: list[InsertionTrial]
    example: dict
