"""The tuple rows of one log: each complete action paired with its result and images, its
executed pose checked, its object and goal images (thesis sections 5.5.1, 6)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pyarrow as pa

from pipeline.convert.log import Scene, checked_messages, run_fields
from pipeline.convert.report import POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, Counts
from pipeline.geometry import Pose, PoseError
from pipeline.messages import (
    ACTION_SCHEMA,
    ACTION_TOPIC,
    FLAG_POSE_ERROR,
    FLAG_UNSTABLE,
    RESULT_SCHEMA,
    RESULT_TOPIC,
    LogFormatError,
    LogMessage,
    LogReadResult,
)
from pipeline.object_image import OBJECT_SCENE
from pipeline.schema import (
    EXECUTED_POSE_COLUMNS,
    OBJECT_COLUMNS,
    TUPLE_SCHEMA,
)

_ACTION_COLUMNS = (
    "action_id",
    "scene",
    "policy",
    "model_id",
    "primitive",
    "primitive_index",
    "rotation_index",
    "gripper_width_m",
    "estimated_reward",
)
_RESULT_COLUMNS = (
    "reward",
    "grasp_success",
    "collision",
    "final_gripper_width_m",
    "duration_s",
    "flags",
)
_POSE_KEYS = ("x", "y", "z", "a", "b", "c")


_OFFSET_COLUMNS = ("index", "grasp_index")
"""Columns that hold row numbers: shifted when the rows of one log join those before it."""


class Columns:
    """Tuple columns as Python lists, filled row by row, turned into one Arrow table.

    The rows of one log are added with :meth:`add` (row and episode numbers from 0), and the
    logs are put together with :meth:`extend`, which renumbers them.
    """

    def __init__(self) -> None:
        self.data: dict[str, list] = {name: [] for name in TUPLE_SCHEMA.names}
        self._episodes: dict[int, int] = {}
        self._frames: dict[int, int] = {}
        self._starts_ns: dict[int, int] = {}
        """Log time of each episode's first action."""

    def __len__(self) -> int:
        return len(self.data["index"])

    def extend(self, other: Columns) -> None:
        """Append the rows of ``other``, their row and episode numbers after those here."""
        rows, episodes = len(self), max(self.data["episode_index"], default=-1) + 1
        for name, values in other.data.items():
            if name in _OFFSET_COLUMNS:
                values = [None if v is None else v + rows for v in values]
            elif name == "episode_index":
                values = [v + episodes for v in values]
            self.data[name].extend(values)

    def add(
        self,
        source: str,
        run: tuple,
        action: LogMessage,
        result: dict,
        images: tuple,
        obj: dict,
        place: dict,
        executed: dict,
    ) -> None:
        """One row: ``run`` ``(seed, round, object_set)``, ``images`` from :func:`_row_images`,
        ``obj`` the :data:`~pipeline.schema.OBJECT_COLUMNS` from :func:`_object_image`,
        ``place`` the :data:`~pipeline.schema.PLACE_COLUMNS` from :func:`_place_columns`,
        ``executed`` the :data:`~pipeline.schema.EXECUTED_POSE_COLUMNS` from
        :func:`_executed_pose` (``result["flags"]`` already holds its ``pose_error``)."""
        a = action.data
        episode = self._episodes.setdefault(a["episode_index"], len(self._episodes))
        frame = self._frames.get(episode, 0)
        self._frames[episode] = frame + 1
        start_ns = self._starts_ns.setdefault(episode, action.log_time_ns)
        camera, (depth_before, color_before), (depth_after, color_after) = images
        seed, round_index, object_set = run
        row = {
            "index": len(self),
            "episode_index": episode,
            "frame_index": frame,
            "timestamp": (action.log_time_ns - start_ns) / 1e9,
            "log_time_ns": action.log_time_ns,
            "source_file": source,
            "seed": seed,
            "round": round_index,
            "object_set": object_set,
            "pixel_size_m": camera.pixel_size_m,
            "camera_height_m": camera.height_m,
            "image_width": camera.width_px,
            "image_height": camera.height_px,
            "depth_before": depth_before,
            "color_before": color_before,
            "depth_after": depth_after,
            "color_after": color_after,
        }
        row |= {name: a[name] for name in _ACTION_COLUMNS}
        row |= {f"pose_{key}": a["pose"][key] for key in _POSE_KEYS}
        row |= {name: result[name] for name in _RESULT_COLUMNS}
        row |= obj | place | executed
        for name, value in row.items():
            self.data[name].append(value)

    def table(self) -> pa.Table:
        """The rows, ``next.done`` set on the last row of each episode."""
        episodes = self.data["episode_index"]
        last = {episode: row for row, episode in enumerate(episodes)}
        done = [last[episode] == row for row, episode in enumerate(episodes)]
        return pa.table({**self.data, "next.done": done}, schema=TUPLE_SCHEMA)


class LogRows(NamedTuple):
    """One log converted: its rows (numbered from 0) and its counts."""

    columns: Columns
    counts: Counts


def convert_log(path: Path, source: str, log: LogReadResult, pixel_size_m: float) -> LogRows:
    """The rows of the complete actions of one log, and the counts of the others."""
    rows = LogRows(Columns(), Counts())
    columns, counts = rows
    if log.truncated:
        counts.truncated_files += 1
        counts.truncated_names.append(source)
    run = run_fields(path, log)
    actions = checked_messages(path, log, ACTION_TOPIC, ACTION_SCHEMA)
    results = {
        m.data["action_id"]: m.data
        for m in checked_messages(path, log, RESULT_TOPIC, RESULT_SCHEMA)
    }
    names = sorted({m.data["scene"] for m in actions})
    scenes = {name: Scene(path, name, log, pixel_size_m) for name in names}
    objects = Scene(path, OBJECT_SCENE, log, pixel_size_m=None)
    counts.actions += len(actions)
    rows_of_actions: dict[int, int] = {}
    for action in actions:
        result = results.get(action.data["action_id"])
        scene = scenes[action.data["scene"]]
        before_t = action.data["image_time_ns"]
        after_t = None if result is None else result["image_time_ns"]
        if result is not None and FLAG_UNSTABLE in result["flags"]:
            counts.skipped_unstable += 1
        elif result is None or not _has_images(scene, before_t, after_t):
            counts.skipped_incomplete += 1
        else:
            images = _row_images(scene, before_t, after_t)
            place = _place_columns(scene, action.data, rows_of_actions, counts)
            rows_of_actions[action.data["action_id"]] = len(columns)
            obj = _object_image(objects, result, counts)
            result, executed = _executed_pose(action.data, result, counts)
            columns.add(source, run, action, result, images, obj, place, executed)
    return rows


def _has_images(scene: Scene, before_t: int, after_t: int | None) -> bool:
    """Whether the depth images an action and its result reference are in the log."""
    return scene.has_depth(before_t) and (after_t is None or scene.has_depth(after_t))


def _row_images(scene: Scene, before_t: int, after_t: int | None) -> tuple:
    """``(camera, (depth, colour) before, (depth, colour) after)`` PNGs of one action."""
    camera, before = scene.pngs(before_t)
    if after_t is None:
        return camera, before, (None, None)
    after_camera, after = scene.pngs(after_t)
    if after_camera != camera:
        raise LogFormatError(
            f"{scene.path}: {scene.scene} camera changed between {before_t} and {after_t} ns "
            f"({camera} -> {after_camera}); one row holds images of one camera"
        )
    return camera, before, after


_NO_EXECUTED_POSE = dict.fromkeys(EXECUTED_POSE_COLUMNS)


def _executed_pose(action: dict, result: dict, counts: Counts) -> tuple[dict, dict]:
    """``(result, executed pose columns)``: the columns of the result's ``executed_pose``
    (null without one, counted), and the result with ``pose_error`` added to its flags when
    that pose is off the action's command (counted)."""
    executed = result.get("executed_pose")
    if executed is None:
        counts.without_executed_pose += 1
        return result, _NO_EXECUTED_POSE
    error = PoseError.between(Pose.from_dict(action["pose"]), Pose.from_dict(executed))
    if error.exceeds(POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, stopped_on_contact=result["collision"]):
        counts.pose_errors += 1
        result = result | {"flags": [*result["flags"], FLAG_POSE_ERROR]}
    pose = Pose.from_dict(executed).to_dict()
    return result, {f"executed_pose_{key}": pose[key] for key in _POSE_KEYS}


_NO_OBJECT_IMAGE = dict.fromkeys(OBJECT_COLUMNS)


def _object_image(objects: Scene, result: dict, counts: Counts) -> dict:
    """The object columns of a result: its object image's PNGs at their own pixel size, or
    nulls when it names none or (counted in ``counts``) one the log lacks."""
    t_ns = result.get("object_image_time_ns")
    if t_ns is None:
        return _NO_OBJECT_IMAGE
    if not (objects.has_depth(t_ns) and objects.has_color(t_ns)):
        counts.missing_object_images += 1
        return _NO_OBJECT_IMAGE
    camera, (depth, color) = objects.pngs(t_ns)
    return {
        "object_depth": depth,
        "object_color": color,
        "object_pixel_size_m": camera.pixel_size_m,
    }


def _place_columns(scene: Scene, action: dict, rows: dict[int, int], counts: Counts) -> dict:
    """The :data:`~pipeline.schema.PLACE_COLUMNS` of an action: the row index of the grasp a
    place sets down (``rows`` maps the log's action ids to rows written so far; null if that
    grasp was skipped) and the goal image on the place scene's topics; a goal the log lacks
    is counted in ``counts.missing_goal_images`` and left null."""
    grasp_id = action.get("grasp_action_id")
    goal_t = action.get("goal_image_time_ns")
    goal: tuple[bytes | None, bytes | None] = (None, None)
    if goal_t is not None:
        if scene.has_depth(goal_t):
            _, goal = scene.pngs(goal_t)
        else:
            counts.missing_goal_images += 1
    return {
        "grasp_index": None if grasp_id is None else rows.get(grasp_id),
        "goal_depth": goal[0],
        "goal_color": goal[1],
    }
