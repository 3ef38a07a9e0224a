"""What Foxglove's 3D panel shows of a log: each depth image as a point cloud in its bin frame,
each action as the gripper's jaws at the executed pose (log format 1.4).

The cameras are orthographic, which Foxglove's 3D panel cannot project (it knows pinhole
models), so the panel sees a scene through these two messages instead:

* :func:`point_cloud` -- ``foxglove.PointCloud`` of a depth image, every ``stride_px``-th pixel
  of every ``stride_px``-th row with a depth (row-major from the top-left pixel), at its
  surface point in the bin frame: ``x, y`` of the pixel centre, ``z = height_m - depth``
  (float32 at offsets 0, 4, 8), and with a colour image its ``red, green, blue, alpha``
  (uint8 at 12-15; ``colorMode: rgba-fields`` in the panel);
* :func:`action_scene` -- ``foxglove.SceneUpdate`` of one entity ``"action"`` in the bin
  frame: a grasp or place as its two jaws (cubes of :data:`JAW_SIZE_M`, their inner faces
  ``gripper_width_m`` apart along the yaw ``a``, fingertips at ``z``; a 6-DoF grasp's jaws
  turned with the hand by ``b, c``), a shift as an arrow,
  coloured by the result (green a success, red a failure, orange a shift, whose reward is
  derived offline), with a label; each update replaces the previous action.

Both take only arrays and numbers (no simulator), so a real cell logs them the same way.
"""

from __future__ import annotations

import math

import numpy as np
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose as PoseMessage
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from pipeline.geometry import SHIFT_DISTANCE_M, OrthographicCamera, Pose, shift_offset_local

POINT_CLOUD_STRIDE_PX = 4
"""Every 4th pixel of every 4th row: 6.25 mm apart at the cell's 1.5625 mm pixels, a sixteenth
of the depth image's points."""
JAW_SIZE_M = (0.01, 0.02, 0.04)
"""A drawn jaw: along the closing direction, across it, along the fingers (metres)."""
ACTION_ENTITY = "action"
SUCCESS_RGBA = (0.1, 0.75, 0.2, 0.9)
FAILURE_RGBA = (0.85, 0.1, 0.1, 0.9)
SHIFT_RGBA = (1.0, 0.55, 0.0, 0.9)
_FLOAT32 = PackedElementField.NumericType.FLOAT32
_UINT8 = PackedElementField.NumericType.UINT8


def protobuf_time(t_ns: int) -> Timestamp:
    """Protobuf timestamp of ``t_ns`` nanoseconds (``pipeline.messages`` checks log times)."""
    stamp = Timestamp()
    stamp.FromNanoseconds(t_ns)
    return stamp


def _yaw(a: float) -> Quaternion:
    return Quaternion(w=math.cos(a / 2), x=0.0, y=0.0, z=math.sin(a / 2))


def _identity() -> PoseMessage:
    return PoseMessage(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=_yaw(0.0))


def point_cloud(
    t_ns: int,
    depth: np.ndarray,
    color: np.ndarray | None,
    camera: OrthographicCamera,
    frame_id: str,
    stride_px: int = POINT_CLOUD_STRIDE_PX,
) -> PointCloud:
    """The ``foxglove.PointCloud`` of ``depth`` (H, W) float32 metres along the view axis (NaN
    = none) with ``color`` (H, W, 3) uint8 or None, of ``camera``, in the bin frame ``frame_id``."""
    if stride_px < 1:
        raise ValueError(f"stride_px must be >= 1, got {stride_px}")
    if depth.shape != (camera.height_px, camera.width_px):
        raise ValueError(f"depth is {depth.shape}, its camera {camera.height_px, camera.width_px}")
    v, u = np.mgrid[0 : camera.height_px : stride_px, 0 : camera.width_px : stride_px]
    sampled = depth[v, u]
    keep = np.isfinite(sampled)
    x, y = camera.pixel_to_xy(u[keep], v[keep])
    xyz = np.stack([x, y, camera.depth_to_z(sampled[keep])], axis=1).astype("<f4")
    fields = [PackedElementField(name=n, offset=4 * i, type=_FLOAT32) for i, n in enumerate("xyz")]
    if color is None:
        data = xyz.tobytes()
    else:
        rgba = np.concatenate([color[v, u][keep], np.full((len(xyz), 1), 255, np.uint8)], axis=1)
        record = np.empty(len(xyz), dtype=[("xyz", "<f4", 3), ("rgba", "u1", 4)])
        record["xyz"], record["rgba"] = xyz, rgba
        data = record.tobytes()
        names = ("red", "green", "blue", "alpha")
        fields += [
            PackedElementField(name=n, offset=12 + i, type=_UINT8) for i, n in enumerate(names)
        ]
    return PointCloud(
        timestamp=protobuf_time(t_ns),
        frame_id=frame_id,
        pose=_identity(),
        point_stride=12 if color is None else 16,
        fields=fields,
        data=data,
    )


def point_cloud_xyz(message: PointCloud) -> np.ndarray:
    """(N, 3) float32 x, y, z of a :func:`point_cloud` message."""
    offsets = {f.name: f.offset for f in message.fields}
    if [offsets.get(n) for n in "xyz"] != [0, 4, 8]:
        raise ValueError("not a point cloud of float32 x, y, z at offsets 0, 4, 8")
    raw = np.frombuffer(message.data, np.uint8).reshape(-1, message.point_stride)
    return raw[:, :12].copy().view("<f4")


def _rgba(values: tuple[float, float, float, float]) -> Color:
    return Color(r=values[0], g=values[1], b=values[2], a=values[3])


def action_scene(
    t_ns: int,
    frame_id: str,
    action_id: int,
    primitive: str,
    pose: Pose,
    gripper_width_m: float,
    success: bool,
    reward: float,
) -> SceneUpdate:
    """The ``foxglove.SceneUpdate`` of one action at ``pose`` (the executed pose where measured)
    in the bin frame ``frame_id``; see the module docstring."""
    entity = SceneEntity(
        timestamp=protobuf_time(t_ns),
        frame_id=frame_id,
        id=ACTION_ENTITY,
        frame_locked=False,
        metadata=[
            KeyValuePair(key="action_id", value=str(action_id)),
            KeyValuePair(key="primitive", value=primitive),
            KeyValuePair(key="reward", value=f"{reward:g}"),
        ],
    )
    if primitive.startswith("shift"):
        gx, gy = shift_offset_local(primitive.removeprefix("shift_"))
        entity.arrows.append(
            ArrowPrimitive(
                pose=PoseMessage(
                    position=Vector3(x=pose.x, y=pose.y, z=pose.z),
                    orientation=_yaw(pose.a + math.atan2(gy, gx)),
                ),
                shaft_length=0.7 * SHIFT_DISTANCE_M,
                shaft_diameter=0.006,
                head_length=0.3 * SHIFT_DISTANCE_M,
                head_diameter=0.014,
                color=_rgba(SHIFT_RGBA),
            )
        )
        colour = SHIFT_RGBA
    else:
        colour = SUCCESS_RGBA if success else FAILURE_RGBA
        offset = gripper_width_m / 2 + JAW_SIZE_M[0] / 2  # jaw centre: inner face at width / 2
        w, x, y, z = pose.quaternion()  # the jaws turn with the hand (yaw, and b, c if tilted)
        for sign in (-1.0, 1.0):
            local = np.array([sign * offset, 0.0, JAW_SIZE_M[2] / 2])
            centre = np.array([pose.x, pose.y, pose.z]) + pose.rotation_matrix() @ local
            entity.cubes.append(
                CubePrimitive(
                    pose=PoseMessage(
                        position=Vector3(x=centre[0], y=centre[1], z=centre[2]),
                        orientation=Quaternion(w=w, x=x, y=y, z=z),
                    ),
                    size=Vector3(x=JAW_SIZE_M[0], y=JAW_SIZE_M[1], z=JAW_SIZE_M[2]),
                    color=_rgba(colour),
                )
            )
    entity.texts.append(
        TextPrimitive(
            pose=PoseMessage(
                position=Vector3(x=pose.x, y=pose.y, z=pose.z + JAW_SIZE_M[2] + 0.02),
                orientation=_yaw(0.0),
            ),
            billboard=True,
            font_size=14.0,
            scale_invariant=True,
            color=_rgba(colour),
            text=f"{action_id}: {primitive} r = {reward:g}",
        )
    )
    return SceneUpdate(entities=[entity])
