"""Names of the log format: its name and version, topics, flags, encodings, the partial path."""

from __future__ import annotations

from pathlib import Path

FORMAT_NAME = "primitive-manipulation-log"
"""MCAP header profile and ``name`` of the "format" metadata record."""
FORMAT_VERSION = "1.4"
"""Format version; readers accept every file of the same major version. 1.1 added the optional
``object_image_time_ns`` of :data:`RESULT_SCHEMA`, 1.2 the optional ``grasp_action_id`` and
``goal_image_time_ns`` of :data:`ACTION_SCHEMA` (pick-and-place), 1.3 the optional
``executed_pose`` of :data:`RESULT_SCHEMA` (the measured pose the primitive acted at), 1.4 the
optional Foxglove 3D topics :func:`points_topic` and :data:`ACTION_SCENE_TOPIC`."""
FORMAT_METADATA = "format"
"""Name of the metadata record that holds ``{"name": FORMAT_NAME, "version": ...}``."""

FLAG_UNSTABLE = "unstable"
"""Result flag: the physics went wrong during the action; its outcome must not be learned from."""
FLAG_OBJECTS_RESET = "objects_reset"
"""Result flag: objects that left the workspace were put back after the action."""
FLAG_POSE_ERROR = "pose_error"
"""Tuple flag set by ``pipeline.convert``: the executed pose is too far from the commanded one
(the cell did not do what the action says); labels exclude such rows."""
EXCLUDED_FLAGS = (FLAG_UNSTABLE, FLAG_POSE_ERROR)
"""Flags whose rows no label learns from: untrusted physics, or an action not executed as
commanded."""

TF_TOPIC = "/tf"
ACTION_TOPIC = "/cell/action"
RESULT_TOPIC = "/cell/result"
EPISODE_TOPIC = "/cell/episode"
GRIPPER_TOPIC = "/gripper/state"
GROUND_TRUTH_TOPIC = "/sim/ground_truth"
ACTION_SCENE_TOPIC = "/cell/action_scene"
"""Each action's jaws at its executed pose, ``foxglove.SceneUpdate`` (:mod:`pipeline.foxglove`)."""

DEPTH_ENCODING = "32FC1"
"""Depth images: one little-endian float32 per pixel, metres along the view axis, NaN = none."""
COLOR_ENCODING = "rgb8"
"""Colour images: three uint8 per pixel, R, G, B."""
ORTHOGRAPHIC = "orthographic"
"""``distortion_model`` of an orthographic camera's calibration, and its projection name."""


def depth_topic(scene: str) -> str:
    """Topic of the depth images of ``scene`` (``foxglove.RawImage``, ``32FC1``, metres)."""
    return f"/camera/{scene}/depth"


def color_topic(scene: str) -> str:
    """Topic of the colour images of ``scene`` (``foxglove.RawImage``, ``rgb8``)."""
    return f"/camera/{scene}/color"


def calibration_topic(scene: str) -> str:
    """Topic of the camera calibration of ``scene`` (``foxglove.CameraCalibration``)."""
    return f"/camera/{scene}/calibration"


def projection_topic(scene: str) -> str:
    """Topic of the camera projection of ``scene`` (JSON ``camera.Projection``)."""
    return f"/camera/{scene}/projection"


def points_topic(scene: str) -> str:
    """Topic of the point clouds of ``scene``'s depth images (``foxglove.PointCloud``, bin
    frame; :mod:`pipeline.foxglove`)."""
    return f"/camera/{scene}/points"


def partial_path(path: Path) -> Path:
    """Where :class:`LogWriter` writes ``path`` until it is complete: ``<path>.partial``."""
    return path.with_name(path.name + ".partial")
