"""MCAP logs -> the tuple dataset: one row per complete action (s, a, r, s').

Each log is decoded once (:func:`pipeline.messages.read_log`). Actions and results are paired
by ``action_id``; the before-images are the scene's depth and colour images at the action's
``image_time_ns``, the after-images those at the result's. Images are resampled from the
camera's pixel size to the network's (:data:`pipeline.geometry.NETWORK_PIXEL_SIZE_M`), area
averaged, and stored as PNG through :mod:`pipeline.schema`. Results flagged ``unstable``
(physics the simulator could not trust) and actions whose result or before-images are missing
(a truncated log) are counted and skipped.

A result's ``object_image_time_ns`` names the object image of semantic grasping (thesis
section 5.5.1) on ``/camera/object/*``; its depth and colour are stored at their native
resolution in ``object_depth`` / ``object_color`` with ``object_pixel_size_m``. A result that
names an object image the log lacks keeps its row, with the object columns null, and is
counted.

A result's ``executed_pose`` (log format 1.3) is the measured pose the primitive acted at; it
goes into the ``executed_pose_*`` columns, and a row whose executed pose is more than
:data:`POSE_TOLERANCE_M` or :data:`POSE_TOLERANCE_RAD` off its command (see
:meth:`pipeline.geometry.PoseError.exceeds`) gets the flag ``pose_error``, is counted and
warned about, and no label learns from it: the cell did not do what its action says.

Pick-and-place (thesis chapter 6): a place action's ``grasp_action_id`` becomes the
``grasp_index`` of the grasp's row, and its ``goal_image_time_ns`` names images on the place
scene's own topics, stored like the before-images in ``goal_depth`` / ``goal_color``; a goal
the log lacks is counted and left null.

A file that is not a valid log (foreign, corrupt, a payload that breaks its schema, a camera
that is not orthographic) is refused naming the file, or with ``skip_bad`` left out and
listed in the report. Two logs of the same shard (the same file copied twice) are refused, or
with ``skip_duplicates`` all but one (a complete one if there is one) are left out and
listed. ``python -m pipeline.convert`` is the command line (``--help``); ``stages/convert.py``
is the DVC stage.
"""

from pipeline.convert.batch import convert_logs
from pipeline.convert.cli import REFUSALS, main, run_command
from pipeline.convert.log import find_logs
from pipeline.convert.report import (
    LOG_PATTERNS,
    POSE_TOLERANCE_M,
    POSE_TOLERANCE_RAD,
    RUN_METADATA,
    ConvertConfig,
    ConvertError,
    ConvertReport,
    ConvertWarning,
)

__all__ = [
    "LOG_PATTERNS",
    "POSE_TOLERANCE_M",
    "POSE_TOLERANCE_RAD",
    "REFUSALS",
    "RUN_METADATA",
    "ConvertConfig",
    "ConvertError",
    "ConvertReport",
    "ConvertWarning",
    "convert_logs",
    "find_logs",
    "main",
    "run_command",
]
