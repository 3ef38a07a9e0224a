"""Semantic grasping, evaluated: the records the closed-loop trials write (thesis section
5.5.3, Tables 5.11-5.12, Figs. 5.33, 5.35); :mod:`pipeline.tasks.semantic.report` draws and
writes them. Rates (section 5.5.3):

* grasp rate = successful grasps / attempts,
* selection attempt rate = grasps of the target class / attempts,
* selection grasp rate = grasps of the target class / successful grasps,
* the random baseline of the selection rate, :func:`random_selection_rate`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import OrthographicCamera
from pipeline.object_image import OBJECT_IMAGE_PX
from pipeline.tasks.semantic.controller import DEFAULT_OBJECT_WEIGHT, TABLE_5_12_PHASES

TIMING_PHASES = ("rendering", *TABLE_5_12_PHASES)
"""Rows of Table 5.12 in order; rendering is the camera's, the rest the controller's."""


def random_selection_rate(n: int, m: int) -> float:
    """Selection attempt rate of random grasps that always succeed, n out of m (section 5.5.3).

    The k-th target (k = 0 .. n-1) is one of the m - k objects left:
    (1/m + 1/(m-1) + ... + 1/(m-n+1)) / n. 1 out of 15: 6.7 %; 15 out of 15: 22.1 %.
    """
    if not 0 < n <= m:
        raise ValueError(f"need 0 < n <= m, got n={n}, m={m}")
    return sum(1.0 / (m - k) for k in range(n)) / n


def _ratio(numerator: int, denominator: int) -> float:
    return numerator / denominator if denominator else math.nan


def _json_number(value: float | None) -> float | None:
    return None if value is None or math.isnan(value) else float(value)


@dataclass(frozen=True)
class SemanticScenarioResult:
    """Counts of all trials of one semantic grasping scenario (a row of Table 5.11)."""

    object_set: str
    """Object set of the bin (``sim_collect.objects``): "semantic" (trained classes),
    "colored_cubes", "semantic_unknown"."""
    n: int
    """Targets to take per trial."""
    m: int
    """Objects in the bin at the start."""
    attempts: int
    grasps: int
    """Successful grasps (of any object)."""
    correct: int
    """Successful grasps of an object of the target class."""
    object_weight: float = DEFAULT_OBJECT_WEIGHT
    """w = omega_o of eq. 5.11 / Fig. 5.35 used for selection."""
    picks_per_hour: float | None = None
    """Successful grasps per hour (simulated motion plus controller time), if measured."""
    oracle: SemanticScenarioResult | None = None
    """The ground-truth oracle on the same trials (grasps of the target class only), if run."""

    def __post_init__(self) -> None:
        if not 0 < self.n <= self.m:
            raise ValueError(f"{self.name}: need 0 < n <= m")
        if not 0 <= self.correct <= self.grasps <= self.attempts:
            raise ValueError(
                f"{self.name}: need 0 <= correct ({self.correct}) <= grasps ({self.grasps}) "
                f"<= attempts ({self.attempts})"
            )
        if not 0.0 <= self.object_weight <= 1.0:
            raise ValueError(f"{self.name}: object_weight {self.object_weight} not in [0, 1]")

    @property
    def name(self) -> str:
        """``"<object set>/<n>_of_<m>"``, e.g. ``"semantic/1_of_6"``."""
        return f"{self.object_set}/{self.n}_of_{self.m}"

    @property
    def grasp_rate(self) -> float:
        """Successful grasps / attempts (NaN without attempts)."""
        return _ratio(self.grasps, self.attempts)

    @property
    def selection_attempt_rate(self) -> float:
        """Grasps of the target class / attempts (NaN without attempts)."""
        return _ratio(self.correct, self.attempts)

    @property
    def selection_grasp_rate(self) -> float:
        """Grasps of the target class / successful grasps (NaN without a grasp)."""
        return _ratio(self.correct, self.grasps)

    @property
    def random_selection_attempt_rate(self) -> float:
        return random_selection_rate(self.n, self.m)

    def metrics(self) -> dict:
        """The ``metrics.json`` entry; undefined rates are None."""
        return {
            "object_set": self.object_set,
            "n": self.n,
            "m": self.m,
            "object_weight": self.object_weight,
            "attempts": self.attempts,
            "grasps": self.grasps,
            "correct": self.correct,
            "grasp_rate": _json_number(self.grasp_rate),
            "selection_attempt_rate": _json_number(self.selection_attempt_rate),
            "selection_grasp_rate": _json_number(self.selection_grasp_rate),
            "random_selection_attempt_rate": self.random_selection_attempt_rate,
            "picks_per_hour": _json_number(self.picks_per_hour),
        } | self._oracle_metrics()

    def _oracle_metrics(self) -> dict:
        if self.oracle is None:
            return {}
        o = self.oracle
        return {
            "oracle_attempts": o.attempts,
            "oracle_grasps": o.grasps,
            "oracle_correct": o.correct,
            "oracle_grasp_rate": _json_number(o.grasp_rate),
            "oracle_selection_attempt_rate": _json_number(o.selection_attempt_rate),
            "oracle_selection_grasp_rate": _json_number(o.selection_grasp_rate),
        }


@dataclass(frozen=True)
class SemanticSweep:
    """One scenario at several object weights w (Fig. 5.35)."""

    points: tuple[SemanticScenarioResult, ...]
    """The same scenario at distinct ``object_weight``s."""

    def __post_init__(self) -> None:
        if not self.points:
            raise ValueError("a sweep needs at least one point")
        if len({p.name for p in self.points}) != 1:
            raise ValueError(
                f"a sweep is one scenario, got {sorted({p.name for p in self.points})}"
            )
        weights = [p.object_weight for p in self.points]
        if len(set(weights)) != len(weights):
            raise ValueError(f"{self.name}: repeated object weights {weights}")

    @property
    def name(self) -> str:
        return self.points[0].name

    @property
    def ordered(self) -> tuple[SemanticScenarioResult, ...]:
        """The points by increasing object weight."""
        return tuple(sorted(self.points, key=lambda p: p.object_weight))

    @property
    def best_object_weight(self) -> float | None:
        """The weight of the highest selection attempt rate (ties: the lowest weight); None
        if no point has an attempt."""
        measured = [p for p in self.ordered if p.attempts]
        if not measured:
            return None
        return max(measured, key=lambda p: p.selection_attempt_rate).object_weight

    def metrics(self) -> dict:
        return {
            "points": [p.metrics() for p in self.ordered],
            "best_object_weight": self.best_object_weight,
        }


@dataclass(frozen=True)
class TimingRow:
    """Mean and standard deviation per phase of Table 5.12 over decisions, in ms."""

    name: str
    """E.g. "planar grasping", "semantic grasping", "semantic grasping, cached embedding"."""
    mean_ms: Mapping[str, float]
    """Phase (of :data:`TIMING_PHASES`) -> mean ms."""
    std_ms: Mapping[str, float]
    """Phase -> sample standard deviation, ms (0 for one decision)."""
    count: int
    """Decisions measured."""

    def __post_init__(self) -> None:
        unknown = (set(self.mean_ms) | set(self.std_ms)) - set(TIMING_PHASES)
        if unknown or set(self.mean_ms) != set(self.std_ms):
            raise ValueError(
                f"{self.name}: phases must be among {TIMING_PHASES} with a mean and a std each, "
                f"got {sorted(self.mean_ms)} and {sorted(self.std_ms)}"
            )

    @classmethod
    def from_samples(cls, name: str, samples: Sequence[Mapping[str, float]]) -> TimingRow:
        """Row from per-decision phase timings in ms (each as
        :func:`pipeline.tasks.semantic.controller.table_5_12_timings` gives them, optionally with
        ``"rendering"``); every sample must have the same phases."""
        if not samples:
            raise ValueError(f"{name}: no timing samples")
        phases = set(samples[0])
        if any(set(s) != phases for s in samples):
            raise ValueError(f"{name}: every timing sample must have the same phases")
        values = {k: np.array([s[k] for s in samples], dtype=float) for k in phases}
        ddof = 1 if len(samples) > 1 else 0
        return cls(
            name,
            {k: float(v.mean()) for k, v in values.items()},
            {k: float(v.std(ddof=ddof)) for k, v in values.items()},
            len(samples),
        )

    def metrics(self) -> dict:
        phases = [k for k in TIMING_PHASES if k in self.mean_ms]
        return {"count": self.count} | {
            k: {"mean": self.mean_ms[k], "std": self.std_ms[k]} for k in phases
        }


@dataclass(frozen=True)
class ObjectHeatmap:
    """A target object image and the object reward it gives over the bin (Fig. 5.33 c, d)."""

    title: str
    object_color: np.ndarray
    """(64, 64, 3) uint8 RGB object image."""
    heat: np.ndarray
    """(n, n) object reward r_o per cell of the unrotated output grid (e.g.
    ``controller.heatmap(inference, "object", "max")``), in [0, 1]; NaN where there is none."""


@dataclass(frozen=True)
class SemanticHeatmapSample:
    """A bin image with its grasp reward and the object rewards of targets (Fig. 5.33)."""

    title: str
    color: np.ndarray
    """(H, W, 3) uint8 RGB bin image."""
    camera: OrthographicCamera
    grasp_heat: np.ndarray
    """(n, n) grasp reward r_g per cell of the unrotated output grid, in [0, 1]."""
    x: np.ndarray
    """(n, n) bin-frame x of each cell, metres."""
    y: np.ndarray
    """(n, n) bin-frame y of each cell, metres."""
    targets: tuple[ObjectHeatmap, ...]

    def __post_init__(self) -> None:
        cam = self.camera
        if np.shape(self.color) != (cam.height_px, cam.width_px, 3):
            raise ValueError(
                f"{self.title}: color {np.shape(self.color)} does not match the camera "
                f"({cam.height_px}, {cam.width_px}, 3)"
            )
        heat = np.shape(self.grasp_heat)
        shapes = [np.shape(self.x), np.shape(self.y), *(np.shape(t.heat) for t in self.targets)]
        if len(heat) != 2 or any(s != heat for s in shapes):
            raise ValueError(f"{self.title}: every heat map, x and y must be one 2-D shape")
        for target in self.targets:
            if np.shape(target.object_color) != (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3):
                raise ValueError(
                    f"{self.title}: object image {np.shape(target.object_color)} is not "
                    f"({OBJECT_IMAGE_PX}, {OBJECT_IMAGE_PX}, 3)"
                )
