"""The offline place error: where a pick-and-place model would place, on logged places.

A real hindsight sample (section 6.4) is an executed grasp, the place scene before the place
and its result image. The result is by construction a goal that the executed place reached,
so the model can be asked what the controller asks it (Fig. 6.7 steps 1-4 and the merge NN of
step 9): which place pose of that scene best reaches that goal image with that grasp. The
answer is the argmax of r_p = merge(z_g - z_p) over every selectable place pose of every
rotation, z_g the grasp NN's embedding of the executed grasp's window; its distance to the
executed place pose is the *offline place error*:

* translation: the distance in the plane between the two place poses, mm;
* yaw: their difference wrapped to (-90, 90] degrees. The controller's rotations span pi,
  so an object that needs a yaw outside them is placed at the other end of the span; for
  the place objects, which look alike turned by pi, that is the same result. It knows
  nothing of the objects' further symmetries (a cube's quarter turns, an upright cylinder's
  every turn), so its median is informative only on objects without them; the translation
  is what the monitors watch.

Unlike the validation BCE and rank metrics (:mod:`pipeline.tasks.place.training`), which
score the noise samples of the labels, this scores every pose the controller can choose, so
it also sees the windows that show part of the placed object. On the five training seeds of
the default round 1 it ordered the models by their simulated placement error better than
``val_rp_rank`` did (docs/results.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.schema import camera_of, decode_color_png, decode_depth_png
from pipeline.tasks.place.controller import PickPlaceController
from pipeline.tasks.place.labels import HINDSIGHT
from pipeline.tasks.place.samples import PlaceSamples, tuple_rows

_POSE_COLUMNS = ("pose_x", "pose_y", "pose_a")


@dataclass(frozen=True)
class LoggedPlaces:
    """The executed places of some hindsight samples, with their full place images."""

    grasp_windows: torch.Tensor
    """(N, C, 32, 32) network inputs of the executed grasps (as training crops them)."""
    place_depth: list[np.ndarray]
    """N (H, W) float32 depth images of the place scene before the place, metres."""
    result_depth: list[np.ndarray]
    """N (H, W) depth images of the result: the goal the executed place reached."""
    place_color: list[np.ndarray | None]
    """N (H, W, 3) uint8 colour images before the place, or None (depth models)."""
    result_color: list[np.ndarray | None]
    cameras: list[OrthographicCamera]
    place_pose: np.ndarray
    """(N, 3) the executed place poses (x m, y m, a rad) in the place bin's frame."""

    def __len__(self) -> int:
        return len(self.cameras)


def logged_places(
    tuples_path: Path, samples: PlaceSamples, count: int, color: bool, seed: int
) -> LoggedPlaces:
    """Up to ``count`` of the ``hindsight`` samples of ``samples`` (drawn without replacement
    by ``seed``), with their place rows' images read from the tuples. ``ValueError`` where
    ``samples`` holds none or the tuples lack their rows."""
    rows = np.flatnonzero(samples.kind == HINDSIGHT)
    if rows.size == 0:
        raise ValueError("no hindsight samples: the offline place error has no places to score")
    rng = np.random.default_rng([seed, 8])
    rows = np.sort(rng.choice(rows, size=min(count, rows.size), replace=False))
    indices = samples.place_index[rows]
    table = tuple_rows(tuples_path, np.unique(indices), "rgbd" if color else "depth")
    by_index = {int(r["index"]): r for r in table.to_pylist()}
    places = [by_index[int(i)] for i in indices]

    def colours(column: str) -> list[np.ndarray | None]:
        return [decode_color_png(p[column]) if color else None for p in places]

    return LoggedPlaces(
        grasp_windows=samples.grasp_windows(rows),
        place_depth=[decode_depth_png(p["depth_before"]) for p in places],
        result_depth=[decode_depth_png(p["depth_after"]) for p in places],
        place_color=colours("color_before"),
        result_color=colours("color_after"),
        cameras=[camera_of(p) for p in places],
        place_pose=np.array([[p[c] for c in _POSE_COLUMNS] for p in places], np.float64),
    )


def chosen_places(
    controller: PickPlaceController, places: LoggedPlaces, bin_geometry: BinGeometry
) -> np.ndarray:
    """(N, 3) the place pose (x, y, a) the model's merge NN rates highest for each logged
    grasp, place scene and result image."""
    num_rewards = len(controller.manifest.primitives)
    with torch.inference_mode():
        z_g = controller.backend.grasp(places.grasp_windows).flatten(1)[:, num_rewards:].numpy()
    chosen = np.empty((len(places), 3))
    for k in range(len(places)):
        _, z_p, plan = controller.place_maps(
            places.place_depth[k],
            places.place_color[k],
            places.result_depth[k],
            places.result_color[k],
            places.cameras[k],
            bin_geometry,
        )
        valid = np.flatnonzero(plan.mask)
        logits = controller.merge_logits(z_g[k], z_p.reshape(-1, z_p.shape[-1])[valid])
        r, i, j = np.unravel_index(valid[int(np.argmax(logits))], plan.mask.shape)
        chosen[k] = plan.x[r, i, j], plan.y[r, i, j], plan.angles[r]
    return chosen


def place_error_metrics(chosen: np.ndarray, executed: np.ndarray) -> dict[str, float]:
    """(N, 3) chosen and executed place poses -> ``place_error_mm_median``/``_mean``,
    ``place_error_within_10mm`` (fraction), ``place_yaw_error_deg_median`` and
    ``place_error_places`` (N)."""
    translation_mm = 1000.0 * np.hypot(*(chosen[:, :2] - executed[:, :2]).T)
    yaw = (chosen[:, 2] - executed[:, 2] + np.pi / 2) % np.pi - np.pi / 2
    return {
        "place_error_mm_median": float(np.median(translation_mm)),
        "place_error_mm_mean": float(np.mean(translation_mm)),
        "place_error_within_10mm": float(np.mean(translation_mm <= 10.0)),
        "place_yaw_error_deg_median": float(np.median(np.degrees(np.abs(yaw)))),
        "place_error_places": len(chosen),
    }


def offline_place_error(
    controller: PickPlaceController, places: LoggedPlaces, bin_geometry: BinGeometry
) -> dict[str, float]:
    """:func:`place_error_metrics` of the model's choices on ``places``."""
    return place_error_metrics(chosen_places(controller, places, bin_geometry), places.place_pose)
