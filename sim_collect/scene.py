"""The cell's MuJoCo scene, built in code with ``MjSpec`` (thesis section 4.3, Fig. 5.3 setup).

World frame: z up, the table top at z = 0. Two bins ``bin_a`` and ``bin_b`` stand on the
table at y = -/+ spacing/2; each bin frame (see :mod:`pipeline.geometry`) is at the centre of
its inner floor and has a site and a top-down orthographic camera of the same scene name.

The gripper is a Franka-like parallel-jaw hand carried by Cartesian joints
(:data:`GRIPPER_JOINTS`: x, y, z, yaw; with ``lateral_hinges`` also :data:`LATERAL_JOINTS`, b
about the hand's x after the yaw and c about its y after that, both about the TCP, for 6-DoF
grasping, so that the joint angles are the pose's ``a, b, c``); its two fingers are coupled
(:data:`FINGER_COUPLING_SOLREF`). The hand body's frame is the tool centre point (TCP)
between the fingertips, with z up along the fingers and x the closing direction. Gripper geoms
live in geom group :data:`GRIPPER_GROUP`, which the cameras do not render: the images are
taken with the arm out of view, as with the thesis' camera poses.

Semantic grasping (section 5.5.3) adds a third scene beside the bins, the object table
``OBJECT_SCENE``: a spot on the table at x = :data:`OBJECT_TABLE_X_M` with a top-down
orthographic camera of its own (:data:`OBJECT_CAMERA_HEIGHT_M` above the table, a 10 cm
field of view) that takes the object image of a grasped object set down there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.adaptive import GripperModel
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M, OBJECT_SCENE
from sim_collect.config import CellConfig
from sim_collect.objects import ObjectSpec

SCENES = ("bin_a", "bin_b")
GRIPPER_JOINTS = ("gripper_x", "gripper_y", "gripper_z", "gripper_yaw")
"""The joints of the planar hand: x, y, z of the TCP (metres, world frame) and its yaw."""
LATERAL_JOINTS = ("gripper_b", "gripper_c")
"""The lateral hinges of a 6-DoF hand (``CellConfig.lateral_hinges``), radians."""
LATERAL_RANGE_RAD = math.pi / 2
"""Range of each lateral hinge: +-90 degrees (thesis eq. 5.4 maps to [-pi/2, pi/2])."""
FINGER_JOINTS = ("finger_left", "finger_right")
HAND_BODY = "hand"
WRIST_SITE = "wrist"
WRIST_FORCE_SENSOR = "wrist_force"
WRIST_ACCELEROMETER = "wrist_accelerometer"
"""Added only with ``CellConfig.force_compensation == "measured"``."""
GRIPPER_GROUP = 3

FINGER_HALF_THICKNESS_M = 0.005
FINGER_HALF_WIDTH_M = 0.010
PALM_HALF_SIZE_M = (0.065, 0.025, 0.02)
HAND_MASS_KG = 0.7
FINGER_MASS_KG = 0.03
CARRIAGE_MASS_KG = 0.2
GRIPPER_KP = 20000.0
ROTATION_KP = 200.0
"""Stiffness of the hand's hinges (yaw, b, c), N m per radian."""
FINGER_KP = 3000.0
TABLE_HALF_SIZE_M = (0.45, 0.6, 0.02)
FINGER_SOLREF = (0.004, 1.0)
FINGER_COUPLING_SOLREF = (0.004, 1.0)
"""The fingers are coupled (``finger_left == finger_right``, a joint equality), as a Franka
hand's are by its rack and pinion: the jaws close symmetrically about the TCP and hold the
object there. Without it each finger was its own force-limited servo: closed on an object
both sat at their force limit, nothing kept the pair centred, and the object slid with both
fingers along the closing direction by 5-9 mm during a transfer and back by up to 11 mm when
it touched down (measured), which set the placement error of a perfect pick-and-place."""
FINGER_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
"""Stiff pad contacts: a 30 N grip must not sink millimetres into the object."""
PAD_FRICTION = 1.2
"""Sliding friction of the finger pads; the pads' contact priority makes it the friction of
every pad contact."""
BIN_FRICTION = 0.5
"""Sliding friction of the bin's floor and walls; with priority over the objects it is the
friction of every object-bin contact (a wooden block on a plastic bin: about 0.3-0.5)."""
BIN_TORSION_ROLLING = (0.005, 0.0001)
"""Torsional and rolling friction of the bin (metres: torque per newton of normal force)."""
BIN_CONDIM = 6
"""Contact dimension of the bin's floor and walls (its priority makes it every object-bin
contact's): 6 applies the rolling friction, so a sphere on the floor comes to rest (with 3 it
rolled at a constant 5 cm/s for as long as it was left)."""
BIN_SOLREF = (0.004, 1.0)
"""Stiff bin contacts (time constant 4 ms, critically damped). With MuJoCo's default 0.02 s a
flat hull dropped into the bin sank about 10 mm into the 8 mm floor on impact and stayed there
(7 of 20 lone hulls; measured), out of reach of every grasp."""
SLEEP_TOLERANCE = 0.01
OBJECT_TABLE_X_M = 0.30
"""World x of the object table's spot (the bins stand at x = 0)."""
OBJECT_CAMERA_HEIGHT_M = 0.30
"""Height of the object camera above the table."""
PARKING_Z_M = -1.0
"""Objects not in use are parked this far below the table, out of the workspace."""


@dataclass(frozen=True)
class SceneLayout:
    """World positions derived from a :class:`CellConfig`."""

    config: CellConfig

    def bin_origin(self, scene: str) -> np.ndarray:
        """World position (3,) of a bin frame: the centre of its inner floor; for
        ``OBJECT_SCENE`` the object table's spot on the table top."""
        if scene == OBJECT_SCENE:
            return np.array([OBJECT_TABLE_X_M, 0.0, 0.0])
        sign = -1.0 if scene == SCENES[0] else 1.0
        return np.array([0.0, sign * self.config.bin_spacing_m / 2, self.config.bin_wall_m])

    def home_pose(self, scene: str) -> np.ndarray:
        """Gripper joint target (x, y, z, yaw) above a bin, fingertips clear of the walls."""
        origin = self.bin_origin(scene)
        z = origin[2] + self.config.bin_inner_m[2] + self.config.transfer_height_m
        return np.array([origin[0], origin[1], z, 0.0])


def gripper_model(config: CellConfig) -> GripperModel:
    """The simulated hand as the lateral controller of 6-DoF grasping sees it (its fingers and
    palm, :class:`pipeline.adaptive.GripperModel`)."""
    return GripperModel(
        finger_length_m=config.finger_length_m,
        finger_width_m=2 * FINGER_HALF_WIDTH_M,
        finger_thickness_m=2 * FINGER_HALF_THICKNESS_M,
        palm_length_m=2 * PALM_HALF_SIZE_M[0],
        palm_width_m=2 * PALM_HALF_SIZE_M[1],
        palm_height_m=2 * PALM_HALF_SIZE_M[2],
    )


def gripper_joints(config: CellConfig) -> tuple[str, ...]:
    """The gripper's joints in the order of its joint vector: (x, y, z, yaw[, b, c])."""
    return GRIPPER_JOINTS + (LATERAL_JOINTS if config.lateral_hinges else ())


def _add_bin(spec: mujoco.MjSpec, scene: str, layout: SceneLayout) -> None:
    cfg = layout.config
    length, width, depth = cfg.bin_inner_m
    wall = cfg.bin_wall_m
    origin = layout.bin_origin(scene)
    body = spec.worldbody.add_body(name=scene, pos=[origin[0], origin[1], 0.0])
    rgba = [0.35, 0.45, 0.6, 1.0]
    body.add_geom(
        name=f"{scene}_floor",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[length / 2 + wall, width / 2 + wall, wall / 2],
        pos=[0, 0, wall / 2],
        rgba=rgba,
        friction=[BIN_FRICTION, *BIN_TORSION_ROLLING],
        condim=BIN_CONDIM,
        solref=list(BIN_SOLREF),
        priority=1,
    )
    half_h = depth / 2
    zc = wall + half_h
    walls = {
        "px": ([wall / 2, width / 2 + wall, half_h], [length / 2 + wall / 2, 0, zc]),
        "nx": ([wall / 2, width / 2 + wall, half_h], [-length / 2 - wall / 2, 0, zc]),
        "py": ([length / 2, wall / 2, half_h], [0, width / 2 + wall / 2, zc]),
        "ny": ([length / 2, wall / 2, half_h], [0, -width / 2 - wall / 2, zc]),
    }
    for side, (size, pos) in walls.items():
        body.add_geom(
            name=f"{scene}_wall_{side}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=size,
            pos=pos,
            rgba=rgba,
            friction=[BIN_FRICTION, *BIN_TORSION_ROLLING],
            condim=BIN_CONDIM,
            solref=list(BIN_SOLREF),
            priority=1,
        )
    body.add_site(name=f"{scene}_frame", pos=[0, 0, wall], size=[0.005, 0, 0])
    view_h = cfg.camera_size_px[1] * cfg.pixel_size_m
    body.add_camera(
        name=f"camera_{scene}",
        pos=[0, 0, wall + cfg.camera_height_m],
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC,
        fovy=view_h,
    )


def _add_object_table(spec: mujoco.MjSpec, layout: SceneLayout) -> None:
    """The object table's frame (a site on the table top) and its top-down camera."""
    body = spec.worldbody.add_body(name=OBJECT_SCENE, pos=list(layout.bin_origin(OBJECT_SCENE)))
    body.add_site(name=f"{OBJECT_SCENE}_frame", pos=[0, 0, 0], size=[0.005, 0, 0])
    body.add_camera(
        name=f"camera_{OBJECT_SCENE}",
        pos=[0, 0, OBJECT_CAMERA_HEIGHT_M],
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC,
        fovy=OBJECT_IMAGE_PX * OBJECT_PIXEL_SIZE_M,
    )


def _add_slide(body, name: str, axis, lo: float, hi: float) -> None:
    body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=axis,
        range=[lo, hi],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.05,
    )


def _add_gripper(spec: mujoco.MjSpec, layout: SceneLayout) -> None:
    cfg = layout.config
    reach_y = cfg.bin_spacing_m / 2 + cfg.bin_inner_m[1]
    inertia = [1e-4, 1e-4, 1e-4]
    carriage_x = spec.worldbody.add_body(
        name="carriage_x", mass=CARRIAGE_MASS_KG, inertia=inertia, gravcomp=1.0
    )
    _add_slide(carriage_x, GRIPPER_JOINTS[0], [1, 0, 0], -0.4, 0.4)
    carriage_y = carriage_x.add_body(
        name="carriage_y", mass=CARRIAGE_MASS_KG, inertia=inertia, gravcomp=1.0
    )
    _add_slide(carriage_y, GRIPPER_JOINTS[1], [0, 1, 0], -reach_y, reach_y)
    carriage_z = carriage_y.add_body(
        name="carriage_z", mass=CARRIAGE_MASS_KG, inertia=inertia, gravcomp=1.0
    )
    _add_slide(carriage_z, GRIPPER_JOINTS[2], [0, 0, 1], -0.05, 0.6)
    hand = carriage_z.add_body(
        name=HAND_BODY, mass=HAND_MASS_KG, inertia=[2e-3, 2e-3, 2e-3], gravcomp=1.0
    )
    hand.add_joint(
        name=GRIPPER_JOINTS[3],
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 0, 1],
        range=[-2 * math.pi, 2 * math.pi],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.01,
    )
    # Joints of one body compose in order, each about the axes the ones before it turned:
    # rot_z(yaw) rot_x(b) rot_y(c), the pose convention of pipeline.geometry.
    for name, axis in zip(LATERAL_JOINTS, ([1, 0, 0], [0, 1, 0]), strict=True):
        if cfg.lateral_hinges:
            hand.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=axis,
                range=[-LATERAL_RANGE_RAD, LATERAL_RANGE_RAD],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=0.01,
            )
    finger_length = cfg.finger_length_m
    palm_z = finger_length + PALM_HALF_SIZE_M[2]
    hand.add_geom(
        name="palm",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(PALM_HALF_SIZE_M),
        pos=[0, 0, palm_z],
        rgba=[0.9, 0.9, 0.9, 1],
        group=GRIPPER_GROUP,
        density=0,
    )
    hand.add_site(name=WRIST_SITE, pos=[0, 0, palm_z + PALM_HALF_SIZE_M[2]], size=[0.01, 0, 0])
    for name, sign in zip(FINGER_JOINTS, (-1.0, 1.0), strict=True):
        finger = hand.add_body(
            name=name, mass=FINGER_MASS_KG, inertia=[1e-5, 1e-5, 1e-5], gravcomp=1.0
        )
        finger.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[sign, 0, 0],
            range=[0.0, 0.0435],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=0.01,
        )
        finger.add_geom(
            name=f"{name}_pad",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[FINGER_HALF_THICKNESS_M, FINGER_HALF_WIDTH_M, finger_length / 2],
            pos=[sign * FINGER_HALF_THICKNESS_M, 0, finger_length / 2],
            rgba=[0.2, 0.2, 0.2, 1],
            group=GRIPPER_GROUP,
            friction=[PAD_FRICTION, 0.01, 0.0002],
            condim=4,
            priority=2,
            solref=list(FINGER_SOLREF),
            solimp=list(FINGER_SOLIMP),
            density=0,
        )
    spec.add_exclude(bodyname1=FINGER_JOINTS[0], bodyname2=FINGER_JOINTS[1])
    coupling = spec.add_equality(name="finger_coupling")
    coupling.type = mujoco.mjtEq.mjEQ_JOINT
    coupling.name1, coupling.name2 = FINGER_JOINTS
    coupling.data[0:5] = [0.0, 1.0, 0.0, 0.0, 0.0]  # q_left = 0 + 1 * q_right
    coupling.solref = list(FINGER_COUPLING_SOLREF)
    for joint in gripper_joints(cfg):
        rotation = joint not in GRIPPER_JOINTS[:3]
        act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=ROTATION_KP if rotation else GRIPPER_KP, dampratio=1.0)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-20, 20] if rotation else [-150, 150]
    for joint in FINGER_JOINTS:
        act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=FINGER_KP, dampratio=1.0)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-cfg.grasp_force_n, cfg.grasp_force_n]
    spec.add_sensor(
        name=WRIST_FORCE_SENSOR,
        type=mujoco.mjtSensor.mjSENS_FORCE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=WRIST_SITE,
    )
    if cfg.force_compensation == "measured":
        spec.add_sensor(
            name=WRIST_ACCELEROMETER,
            type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=WRIST_SITE,
        )


def object_body_name(index: int) -> str:
    return f"object_{index:03d}"


def _add_object(spec: mujoco.MjSpec, index: int, obj: ObjectSpec) -> None:
    name = object_body_name(index)
    body = spec.worldbody.add_body(name=name, pos=[0, 0, PARKING_Z_M - 0.2 * index])
    body.add_freejoint(name=f"{name}_joint")
    for k, part in enumerate(obj.parts):
        geom = body.add_geom(
            name=f"{name}_geom{k}",
            pos=list(part.pos),
            quat=list(part.quat),
            density=obj.density_kg_m3,
            friction=[obj.friction, 0.005, 0.0001],
            rgba=list(obj.rgba),
        )
        if part.kind == "mesh":
            mesh_name = f"{name}_mesh{k}"
            spec.add_mesh(name=mesh_name, uservert=np.asarray(part.vertices).ravel().tolist())
            geom.type = mujoco.mjtGeom.mjGEOM_MESH
            geom.meshname = mesh_name
        else:
            geom.type = {
                "box": mujoco.mjtGeom.mjGEOM_BOX,
                "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
                "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
            }[part.kind]
            geom.size = list(part.size) + [0.0] * (3 - len(part.size))


def build_scene(config: CellConfig, objects: list[ObjectSpec]) -> mujoco.MjSpec:
    """The cell's spec: table, two bins and the object table with cameras, the gripper and
    ``objects`` (parked)."""
    layout = SceneLayout(config)
    spec = mujoco.MjSpec()
    spec.modelname = "bin_picking_cell"
    # MjSpec reads angles (hinge ranges, euler) in degrees unless told otherwise: every angle
    # of this scene is in radians (a yaw range of +-2 pi compiled to +-0.11 rad before).
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = config.timestep_s
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = 10.0
    opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    # Settled objects sleep until touched: ~10x faster steps in a still bin.
    opt.sleep_tolerance = SLEEP_TOLERANCE
    spec.visual.global_.offwidth = 1024
    spec.visual.global_.offheight = 1024
    spec.visual.quality.shadowsize = 0
    spec.worldbody.add_light(
        name="top", pos=[0, 0, 1.5], dir=[0, 0, -1], castshadow=False, diffuse=[0.8, 0.8, 0.8]
    )
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_HALF_SIZE_M),
        pos=[0, 0, -TABLE_HALF_SIZE_M[2]],
        rgba=[0.55, 0.5, 0.45, 1],
    )
    for scene in SCENES:
        _add_bin(spec, scene, layout)
    _add_object_table(spec, layout)
    _add_gripper(spec, layout)
    for index, obj in enumerate(objects):
        _add_object(spec, index, obj)
    return spec
