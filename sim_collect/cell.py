"""The simulated cell's physics: the MuJoCo model and data, gripper control and sensing.

:class:`Cell` owns one compiled scene (:mod:`sim_collect.scene`). It steps the physics with
the Ruckig controller of :mod:`sim_collect.motion` in the loop, reads the wrist force sensor
and finger width, renders the top-down cameras, drops objects into bins (or arranges them
against walls, in corners and packed together, :meth:`Cell.arrange_objects`) and watches
MuJoCo's warning counters for instabilities. State is addressed by name, never by raw index.

One module of about 700 lines, on purpose: :class:`Cell` is the one owner of the MuJoCo
model and data (stepping, motion, sensing, rendering, dropping, snapshots); its scene, motion,
arrangements and objects are apart (:mod:`sim_collect.scene`, :mod:`sim_collect.motion`,
:mod:`sim_collect.arrangement`, :mod:`sim_collect.objects`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import mujoco
import numpy as np

from pipeline.geometry import OrthographicCamera, Pose
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M, OBJECT_SCENE
from sim_collect.arrangement import (
    ARRANGE_GAP_M,
    ARRANGE_LIFT_M,
    ARRANGEMENTS,
    arrangement_placement,
    arrangement_probabilities,
)
from sim_collect.config import CellConfig
from sim_collect.motion import KinematicLimits, OnlineTrajectory, TrajectoryState
from sim_collect.objects import ObjectSpec
from sim_collect.scene import (
    FINGER_JOINTS,
    GRIPPER_GROUP,
    HAND_BODY,
    OBJECT_CAMERA_HEIGHT_M,
    PARKING_Z_M,
    SCENES,
    WRIST_ACCELEROMETER,
    WRIST_FORCE_SENSOR,
    WRIST_SITE,
    SceneLayout,
    build_scene,
    gripper_joints,
    object_body_name,
)

INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
    mujoco.mjtWarning.mjWARN_INERTIA,
)
TRANSLATION_DOFS = (0, 1, 2)
ABOVE_BIN_M = 0.5
"""How far above a bin's walls an object still counts as in the bin (it falls into it)."""
REST_SPEED_MPS = 0.01
DROP_LAYER_S = 0.25
"""Objects slower than this (linear) count as settled."""


@dataclass(frozen=True)
class MotionOutcome:
    """How a commanded motion ended: simulated duration and whether a force stopped it."""

    duration_s: float
    force_stop: bool
    peak_force_n: float


@dataclass(frozen=True)
class CellState:
    """A copy of everything that determines how a :class:`Cell` goes on (:meth:`Cell.snapshot`).

    ``data`` is a spare ``MjData`` holding a copy of the physics (``mj_copyData``: time,
    qpos, qvel, warm starts, contacts, warning counters, sleep state); the rest is the cell's
    Python-side control state: the Ruckig trajectory and the finger target and command (m,
    per finger).
    """

    data: mujoco.MjData
    trajectory: TrajectoryState
    finger_target_m: float
    finger_command_m: float


class Cell:
    """A bin-picking cell: physics, gripper, cameras and objects of one compiled scene."""

    def __init__(self, config: CellConfig, objects: list[ObjectSpec]) -> None:
        self.config = config
        self.objects = objects
        self.layout = SceneLayout(config)
        self.spec = build_scene(config, objects)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joints = gripper_joints(config)
        """The gripper's joint vector: (x, y, z, yaw) or, with lateral hinges, (x, y, z, yaw,
        b, c); every target of :meth:`move` has one entry per joint."""
        self._joint_qpos = np.array([m.joint(j).qposadr[0] for j in self.joints])
        self._joint_dof = np.array([m.joint(j).dofadr[0] for j in self.joints])
        self._finger_qpos = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._act = np.array([m.actuator(j).id for j in self.joints])
        self._finger_act = np.array([m.actuator(j).id for j in FINGER_JOINTS])
        self._kv_over_kp = np.array(
            [-m.actuator_biasprm[i, 2] / m.actuator_gainprm[i, 0] for i in self._act]
        )
        self._force_adr = m.sensor(WRIST_FORCE_SENSOR).adr[0]
        self._accelerometer_adr = (
            m.sensor(WRIST_ACCELEROMETER).adr[0]
            if config.force_compensation == "measured"
            else None
        )
        self._wrist_site = m.site(WRIST_SITE).id
        self._hand_mass = float(m.body_subtreemass[m.body(HAND_BODY).id])
        self._finger_geoms = {m.geom(f"{j}_pad").id for j in FINGER_JOINTS}
        self._gripper_geoms = set(np.flatnonzero(m.geom_group == GRIPPER_GROUP).tolist())
        self._object_bodies = np.array(
            [m.body(object_body_name(i)).id for i in range(len(objects))], dtype=int
        )
        self._object_qpos = np.array(
            [m.joint(f"{object_body_name(i)}_joint").qposadr[0] for i in range(len(objects))],
            dtype=int,
        )
        self._object_dof = np.array(
            [m.joint(f"{object_body_name(i)}_joint").dofadr[0] for i in range(len(objects))],
            dtype=int,
        )
        self._geom_object = np.full(m.ngeom, -1)
        for i, body in enumerate(self._object_bodies):
            self._geom_object[m.geom_bodyid == body] = i
        self.limits = KinematicLimits.cartesian(
            ("translation",) * 3 + ("rotation",) * (len(self.joints) - 3), config.dynamics_factor
        )
        self.guarded_limits = self.limits.with_max_velocity(
            config.guarded_speed_mps, TRANSLATION_DOFS
        )
        home = self.home_target(SCENES[0])
        self.data.qpos[self._joint_qpos] = home
        self.data.qpos[self._finger_qpos] = max(config.grasp_widths_m) / 2
        self.trajectory = OnlineTrajectory(home, config.timestep_s)
        self.finger_target_m = max(config.grasp_widths_m) / 2
        self._finger_command_m = self.finger_target_m
        self._apply_controls()
        mujoco.mj_forward(self.model, self.data)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._scene_option = mujoco.MjvOption()
        self._scene_option.geomgroup[GRIPPER_GROUP] = 0
        # Sites are markers, not surfaces: a camera must not see them.
        self._scene_option.sitegroup[:] = 0
        width_px, height_px = config.camera_size_px
        self.camera = OrthographicCamera(
            width_px=width_px,
            height_px=height_px,
            pixel_size_m=config.pixel_size_m,
            height_m=config.camera_height_m,
        )
        self.object_camera = OrthographicCamera(
            width_px=OBJECT_IMAGE_PX,
            height_px=OBJECT_IMAGE_PX,
            pixel_size_m=OBJECT_PIXEL_SIZE_M,
            height_m=OBJECT_CAMERA_HEIGHT_M,
        )
        self.park_objects(range(len(objects)))

    # --- time and stepping -------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def time_ns(self) -> int:
        return round(self.data.time * 1e9)

    def _apply_controls(self) -> None:
        traj = self.trajectory
        # Position servos with damping lag by v * kv / kp: feed the commanded velocity forward.
        self.data.ctrl[self._act] = traj.position + self._kv_over_kp * traj.velocity
        self.data.ctrl[self._finger_act] = self._finger_command_m

    def step(self) -> None:
        """One control cycle: advance the trajectory and fingers, then one physics step."""
        self.trajectory.step()
        max_delta = self.config.finger_speed_mps * self.config.timestep_s
        delta = np.clip(self.finger_target_m - self._finger_command_m, -max_delta, max_delta)
        self._finger_command_m += float(delta)
        self._apply_controls()
        mujoco.mj_step(self.model, self.data)

    # --- snapshots ---------------------------------------------------------------------

    def snapshot(self, into: CellState | None = None) -> CellState:
        """Copy the cell's state (physics and control) to go back to it with :meth:`restore`.

        ``into`` reuses the ``MjData`` of an earlier snapshot instead of allocating one.
        MuJoCo is deterministic, so after ``restore`` the same commands give bit-identical
        physics; take snapshots between motions (the trajectory at rest), as the look-ahead
        of :mod:`sim_collect.oracle` does.
        """
        data = into.data if into is not None else mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.data)
        return CellState(
            data, self.trajectory.snapshot(), self.finger_target_m, self._finger_command_m
        )

    def restore(self, state: CellState) -> None:
        """Go back to a :meth:`snapshot` (which stays valid: it can be restored again)."""
        mujoco.mj_copyData(self.data, self.model, state.data)
        self.trajectory.restore(state.trajectory)
        self.finger_target_m = state.finger_target_m
        self._finger_command_m = state.finger_command_m

    # --- gripper sensing ---------------------------------------------------------------

    def gripper_position(self) -> np.ndarray:
        """Measured joint vector (:attr:`joints`): the TCP's (x, y, z) in the world frame,
        its yaw and, with lateral hinges, b and c; shape (4,) or (6,)."""
        return self.data.qpos[self._joint_qpos].copy()

    def world_pose(self) -> Pose:
        """Measured TCP pose in the world frame (metres, radians)."""
        x, y, z, a, *lateral = map(float, self.gripper_position())
        return Pose(x, y, z, a, *lateral)

    def tcp_pose(self, scene: str) -> Pose:
        """Measured TCP pose in the bin frame of ``scene`` (metres, radians): where the
        primitive actually is, to log beside the commanded pose (``executed_pose``)."""
        world = self.world_pose()
        x, y, z = np.array([world.x, world.y, world.z]) - self.layout.bin_origin(scene)
        return Pose(float(x), float(y), float(z), world.a, world.b, world.c)

    def gripper_width(self) -> float:
        """Measured opening between the finger pads, metres."""
        return float(self.data.qpos[self._finger_qpos].sum())

    def wrist_force(self) -> np.ndarray:
        """External force on the hand in the world frame (3,), newtons.

        The site force sensor measures what the arm exerts on the hand; its static part
        (the hand's weight) and its inertial part are removed: the hand's mass times the
        commanded acceleration, or with ``CellConfig.force_compensation == "measured"`` the
        wrist accelerometer's (which reads a - g in the site frame).
        """
        reading = self.data.sensordata[self._force_adr : self._force_adr + 3]
        rotation = self.data.site_xmat[self._wrist_site].reshape(3, 3)
        exerted = rotation @ reading
        gravity = self.model.opt.gravity
        if self._accelerometer_adr is None:
            accel_minus_g = self.trajectory.acceleration[:3] - gravity
        else:
            adr = self._accelerometer_adr
            accel_minus_g = rotation @ self.data.sensordata[adr : adr + 3]
        return -(exerted - self._hand_mass * accel_minus_g)

    def wrist_force_magnitude(self) -> float:
        return float(np.linalg.norm(self.wrist_force()))

    # --- motions -----------------------------------------------------------------------

    def world_target(self, scene: str, pose: Pose, exact_yaw: bool = False) -> np.ndarray:
        """Joint target (:attr:`joints`) for a bin-frame pose, yaw unwrapped near the current.

        The empty jaws are symmetric under a half turn about their z, so by default the pose
        is the one of ``pose`` and :meth:`~pipeline.geometry.Pose.jaw_flipped` whose yaw is in
        [-pi, pi] and nearest the current one. An object in the hand is not: with
        ``exact_yaw`` the yaw is ``pose.a`` itself, so that a grasp and the place that sets
        its object down turn the object by exactly the difference of their angles (the
        rotation their image windows imply; pick-and-place, section 6.2). ValueError for a
        tilted pose (b or c not 0) on a cell without lateral hinges.
        """
        if not pose.is_planar and len(self.joints) == 4:
            raise ValueError(
                f"pose {pose} is tilted (b, c not 0) but the cell has no lateral hinges "
                "(CellConfig.lateral_hinges)"
            )
        origin = self.layout.bin_origin(scene)
        if not exact_yaw:
            yaw_now = self.trajectory.position[3]
            flipped = pose.jaw_flipped()
            turned_back = Pose(pose.x, pose.y, pose.z, pose.a - np.pi, flipped.b, flipped.c)
            candidates = [p for p in (turned_back, pose, flipped) if abs(p.a) <= np.pi]
            pose = min(candidates, key=lambda p: abs(p.a - yaw_now))
        xyz = [origin[0] + pose.x, origin[1] + pose.y, origin[2] + pose.z]
        lateral = [pose.b, pose.c][: len(self.joints) - 4]
        return np.array([*xyz, float(pose.a), *lateral])

    def home_target(self, scene: str) -> np.ndarray:
        """Joint target above ``scene``'s bin, fingertips clear of the walls, the hand level
        (:meth:`~sim_collect.scene.SceneLayout.home_pose`, b = c = 0)."""
        home = self.layout.home_pose(scene)
        return np.concatenate([home, np.zeros(len(self.joints) - len(home))])

    def move(
        self,
        target: np.ndarray,
        *,
        guard_force_n: float | None = None,
        max_time_s: float = 10.0,
        retract_m: float | None = None,
        straight: bool = False,
    ) -> MotionOutcome:
        """Run a Ruckig motion to ``target`` (:attr:`joints`); a guarded one stops on force.

        A guarded motion (``guard_force_n`` set) runs at the guarded speed; on a wrist force
        above ``guard_force_n`` the trajectory brakes at once (velocity interface) and the
        gripper goes back to ``retract_m`` (default: the config's) above where the stop
        triggered along +z (section 5.1.1; 0 keeps the contact). ``straight`` runs the motion
        along the straight line to ``target`` (Ruckig's phase synchronization), a guarded one
        at the guarded speed along that line, and retracts back along it: the approach of a
        tilted primitive along its finger axis.
        """
        start = self.time_s
        guarded = guard_force_n is not None
        limits = self.guarded_limits if guarded else self.limits
        origin = self.trajectory.position
        if straight and guarded:
            limits = self._along_line_limits(np.asarray(target, float) - origin)
        self.trajectory.move_to(target, limits, straight=straight)
        peak = 0.0
        force_stop = False
        while self.time_s - start < max_time_s:
            self.step()
            if guarded:
                force = self.wrist_force_magnitude()
                peak = max(peak, force)
                if force > guard_force_n:
                    force_stop = True
                    break
            if self.trajectory.done:
                break
        if force_stop:
            back = self.config.retract_m if retract_m is None else retract_m
            line = np.asarray(origin[:3], float) - np.asarray(target[:3], float)
            along = line / np.linalg.norm(line) if straight else None
            self._brake_and_retract(self.gripper_position()[:3], back, limits, max_time_s, along)
        return MotionOutcome(self.time_s - start, force_stop, peak)

    def _along_line_limits(self, delta: np.ndarray) -> KinematicLimits:
        """Guarded limits for a straight motion by ``delta`` (joint vector): the translation
        speed along the line at most the guarded speed (each axis capped by its share)."""
        direction = np.abs(delta[:3]) / max(float(np.linalg.norm(delta[:3])), 1e-12)
        caps = np.maximum(self.config.guarded_speed_mps * direction, 1e-4)
        velocity = list(self.guarded_limits.velocity)
        velocity[:3] = [min(v, float(c)) for v, c in zip(velocity[:3], caps, strict=True)]
        return KinematicLimits(
            tuple(velocity), self.guarded_limits.acceleration, self.guarded_limits.jerk
        )

    def _brake_and_retract(
        self,
        contact: np.ndarray,
        retract_m: float,
        limits: KinematicLimits,
        max_time_s: float,
        back: np.ndarray | None = None,
    ) -> None:
        """Brake, then go ``retract_m`` back from where the force stop triggered (``contact``,
        world x, y, z): straight up, x and y where braking ended (``back`` None), or along the
        unit vector ``back`` (world frame) in a straight line, a tilted approach's retraction."""
        self.trajectory.brake(limits)
        start = self.time_s
        while not self.trajectory.done and self.time_s - start < max_time_s:
            self.step()
        retract = self.trajectory.position.copy()
        if back is None:
            retract[2] = contact[2] + retract_m
        else:
            retract[:3] = contact + retract_m * back
        self.trajectory.move_to(retract, limits, straight=back is not None)
        while not self.trajectory.done and self.time_s - start < max_time_s:
            self.step()

    def actuate_fingers(self, width_m: float, max_time_s: float = 2.0) -> float:
        """Drive the fingers to an opening; stop early once they stall on an object.

        An opening starts from where the fingers are: after a close on an object the command
        has run on towards the target while the object holds the fingers apart, and ramping
        it back from there would leave the fingers clamped (a real gripper starts a new move
        from its measured position). Returns the simulated duration in seconds.
        """
        self.finger_target_m = float(np.clip(width_m / 2, 0.0, 0.0435))
        if self.finger_target_m > self._finger_command_m:
            measured = max(self._finger_command_m, float(np.max(self.data.qpos[self._finger_qpos])))
            self._finger_command_m = min(measured, self.finger_target_m)
        start = self.time_s
        stall_steps = 0
        last = self.gripper_width()
        while self.time_s - start < max_time_s:
            self.step()
            width = self.gripper_width()
            commanded_reached = self._finger_command_m == self.finger_target_m
            stall_steps = stall_steps + 1 if abs(width - last) < 2e-6 else 0
            last = width
            if commanded_reached and (
                abs(width / 2 - self.finger_target_m) < 5e-4 or stall_steps > 10
            ):
                break
            if stall_steps > 25:
                break
        return self.time_s - start

    def wait(self, duration_s: float) -> None:
        steps = round(duration_s / self.config.timestep_s)
        for _ in range(steps):
            self.step()

    # --- objects -----------------------------------------------------------------------

    def object_positions(self) -> np.ndarray:
        """(N, 3) world positions of the object bodies."""
        return self.data.xpos[self._object_bodies].copy()

    def object_quaternions(self) -> np.ndarray:
        """(N, 4) world orientations (w, x, y, z) of the object bodies."""
        return self.data.xquat[self._object_bodies].copy()

    def scene_of_objects(self) -> list[str | None]:
        """For each object, the bin whose inner box holds its centre, or None.

        An object above a bin's inner box (up to ``ABOVE_BIN_M``) counts as in it: one just
        dropped there is still falling when the action ends.
        """
        positions = self.object_positions()
        result: list[str | None] = []
        length, width, depth = self.config.bin_inner_m
        for p in positions:
            found = None
            for scene in SCENES:
                local = p - self.layout.bin_origin(scene)
                inside = abs(local[0]) <= length / 2 and abs(local[1]) <= width / 2
                if inside and -0.01 <= local[2] <= depth + ABOVE_BIN_M:
                    found = scene
            result.append(found)
        return result

    def objects_in(self, scene: str) -> list[int]:
        return [i for i, s in enumerate(self.scene_of_objects()) if s == scene]

    def held_objects(self) -> list[int]:
        """Indices of objects touching both finger pads (sim-only ground truth)."""
        touching: dict[int, set[int]] = {}
        for c in self.data.contact[: self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            for finger, other in ((g1, g2), (g2, g1)):
                if finger in self._finger_geoms and self._geom_object[other] >= 0:
                    touching.setdefault(int(self._geom_object[other]), set()).add(finger)
        return sorted(i for i, fingers in touching.items() if len(fingers) == 2)

    def park_objects(self, indices) -> None:
        """Move objects out of the workspace (below the table), at rest."""
        for i in indices:
            adr = self._object_qpos[i]
            self.data.qpos[adr : adr + 7] = [0.0, 0.0, PARKING_Z_M - 0.2 * i, 1, 0, 0, 0]
            self.data.qvel[self._object_dof[i] : self._object_dof[i] + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def drop_objects(self, indices, scene: str, rng: np.random.Generator) -> None:
        """Drop objects from random poses above a bin, a layer at a time, and let them settle.

        Within a layer the bounding spheres do not overlap, so nothing starts inside
        anything else; each layer falls for ``DROP_LAYER_S`` before the next is placed.
        """
        pending = list(indices)
        length, width, depth = self.config.bin_inner_m
        origin = self.layout.bin_origin(scene)
        while pending:
            placed: list[tuple[np.ndarray, float]] = []
            z_base = origin[2] + depth + 0.01
            for i in list(pending):
                r = self.objects[i].bounding_radius_m
                half = np.array([max(length / 2 - r, 0.0), max(width / 2 - r, 0.0)])
                for _ in range(20):
                    xy = origin[:2] + rng.uniform(-half, half)
                    xyz = np.array([xy[0], xy[1], z_base + r])
                    if all(np.linalg.norm(xyz - p) > r + q for p, q in placed):
                        break
                else:
                    continue
                placed.append((xyz, r))
                pending.remove(i)
                quat = rng.normal(size=4)
                quat /= np.linalg.norm(quat)
                adr = self._object_qpos[i]
                self.data.qpos[adr : adr + 7] = [*xyz, *quat]
                self.data.qvel[self._object_dof[i] : self._object_dof[i] + 6] = 0.0
            mujoco.mj_forward(self.model, self.data)
            self.wait(DROP_LAYER_S)
        self.settle()

    def object_extents(self, index: int, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World-axis-aligned box of an object whose body has orientation ``rotation`` (3, 3).

        Returns ``(lo, hi)``, each (3,), relative to the body origin: exact for boxes,
        spheres, cylinders, capsules, ellipsoids and (the vertices of) meshes.
        """
        m = self.model
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        geom_rotation = np.empty(9)
        for g in np.flatnonzero(self._geom_object == index):
            mujoco.mju_quat2Mat(geom_rotation, m.geom_quat[g])
            rot = rotation @ geom_rotation.reshape(3, 3)
            centre = rotation @ m.geom_pos[g]
            size = m.geom_size[g]
            kind = m.geom_type[g]
            if kind == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = m.geom_dataid[g]
                adr, num = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
                points = m.mesh_vert[adr : adr + num] @ rot.T + centre
                lo = np.minimum(lo, points.min(axis=0))
                hi = np.maximum(hi, points.max(axis=0))
                continue
            axis = np.abs(rot[:, 2])
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                half = np.abs(rot) @ size
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                half = np.full(3, size[0])
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                half = size[1] * axis + size[0] * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
            elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                half = size[1] * axis + size[0]
            elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
                half = np.sqrt((rot**2) @ size**2)
            else:
                # Anything else: the box about MuJoCo's local bounding box.
                aabb_centre, aabb_half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
                centre = centre + rot @ aabb_centre
                half = np.abs(rot) @ aabb_half
            lo = np.minimum(lo, centre - half)
            hi = np.maximum(hi, centre + half)
        return lo, hi

    def arrange_objects(
        self,
        indices,
        scene: str,
        rng: np.random.Generator,
        weights: dict[str, float] | None = None,
        gap_m: tuple[float, float] = ARRANGE_GAP_M,
    ) -> list[str]:
        """Put objects upright into a bin where many cannot be grasped directly (section 5.4).

        For each object in order an arrangement of
        :data:`~sim_collect.arrangement.ARRANGEMENTS` is drawn with probabilities ``weights``
        (name -> weight, missing names weigh 0; default
        :data:`~sim_collect.arrangement.DEFAULT_ARRANGEMENT_WEIGHTS`): ``corner`` (its box
        ``gap_m`` from two walls that meet, by default 1-2 mm), ``wall`` (``gap_m`` from one
        wall, anywhere along it), ``packed`` (``gap_m`` beside the box of an object already
        in the bin, facing it; ``wall`` while there is none) or ``free`` (anywhere, at least
        ``gap_m[0]`` from the walls); the geometry is
        :func:`~sim_collect.arrangement.arrangement_placement`. The object stands upright,
        turned about z only, its lowest point just above the floor. A position whose xy box
        overlaps an object already in the bin is redrawn a few times; then ``free`` is tried,
        and an object that still does not fit is dropped as by :meth:`drop_objects`. All
        objects then settle.

        Returns the arrangement used per object of ``indices`` (``"drop"`` if dropped).
        """
        indices = list(indices)
        probabilities = arrangement_probabilities(weights)
        self.park_objects(indices)
        origin = self.layout.bin_origin(scene)
        boxes = []
        for i in self.objects_in(scene):
            lo, hi = self.object_extents(i, self.data.xmat[self._object_bodies[i]].reshape(3, 3))
            position = self.data.xpos[self._object_bodies[i]] - origin
            boxes.append(((position + lo)[:2], (position + hi)[:2]))
        used: list[str] = []
        dropped: list[int] = []
        for i in indices:
            name = ARRANGEMENTS[int(rng.choice(len(ARRANGEMENTS), p=probabilities))]
            if name == "packed" and not boxes:
                name = "wall"
            placement = None
            for candidate in dict.fromkeys((name, "free")):
                placement = arrangement_placement(
                    partial(self.object_extents, i),
                    self.config.bin_inner_m,
                    candidate,
                    boxes,
                    rng,
                    gap_m,
                )
                if placement is not None:
                    name = candidate
                    break
            if placement is None:
                used.append("drop")
                dropped.append(i)
                continue
            position, yaw, box = placement
            boxes.append(box)
            used.append(name)
            adr = self._object_qpos[i]
            quat = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            self.data.qpos[adr : adr + 7] = [*(origin + position), *quat]
            self.data.qvel[self._object_dof[i] : self._object_dof[i] + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        if dropped:
            self.drop_objects(dropped, scene, rng)
        else:
            self.settle()
        return used

    def settle(self) -> float:
        """Step until every object is at rest (or ``settle_time_s``). Returns the duration."""
        start = self.time_s
        min_time = 0.2
        while self.time_s - start < self.config.settle_time_s:
            for _ in range(25):
                self.step()
            if self.time_s - start > min_time and self.max_object_speed() < REST_SPEED_MPS:
                break
        return self.time_s - start

    def max_object_speed(self) -> float:
        if len(self._object_dof) == 0:
            return 0.0
        lin = np.stack([self.data.qvel[d : d + 3] for d in self._object_dof])
        return float(np.max(np.linalg.norm(lin, axis=1)))

    def max_penetration_m(self) -> float:
        """Deepest current contact penetration (positive metres), 0 if none."""
        if self.data.ncon == 0:
            return 0.0
        return float(max(0.0, -np.min(self.data.contact.dist[: self.data.ncon])))

    # --- health ------------------------------------------------------------------------

    def instability_count(self) -> int:
        """Sum of MuJoCo's warning counters that signal a simulation that went wrong."""
        return int(sum(self.data.warning[w].number for w in INSTABILITY_WARNINGS))

    def recover(self, time_s: float, scene: str, rng: np.random.Generator) -> None:
        """Restart after an instability (MuJoCo may have reset its data): keep the clock
        running from ``time_s``, park the gripper above ``scene``, drop every object anew."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = time_s
        home = self.layout.home_pose(scene)
        self.data.qpos[self._joint_qpos] = home
        self.finger_target_m = self._finger_command_m = max(self.config.grasp_widths_m) / 2
        self.data.qpos[self._finger_qpos] = self.finger_target_m
        self.trajectory.hold(home)
        self._apply_controls()
        self.drop_objects(range(len(self.objects)), scene, rng)

    # --- cameras -----------------------------------------------------------------------

    def camera_of(self, scene: str) -> OrthographicCamera:
        """The orthographic camera of a bin or of the object table (``OBJECT_SCENE``)."""
        return self.object_camera if scene == OBJECT_SCENE else self.camera

    def render(self, scene: str, color: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Top-down images of a scene: depth (H, W) float32 metres and colour (H, W, 3) uint8.

        The size is that of :meth:`camera_of` the scene. Neither the gripper nor any site
        marker is rendered (the arm is out of the camera's view when it takes an image); the
        depth is the orthographic distance along the viewing axis.
        """
        camera = self.camera_of(scene)
        size = (camera.height_px, camera.width_px)
        if size not in self._renderers:
            self._renderers[size] = mujoco.Renderer(self.model, height=size[0], width=size[1])
        renderer = self._renderers[size]
        renderer.update_scene(self.data, camera=f"camera_{scene}", scene_option=self._scene_option)
        renderer.enable_depth_rendering()
        depth = renderer.render().astype(np.float32)
        renderer.disable_depth_rendering()
        rgb = renderer.render().copy() if color else None
        return depth, rgb

    def set_down_on_table(self, index: int, rng: np.random.Generator) -> None:
        """Put object ``index`` upright at the object table's spot, turned by a random yaw, and
        let it settle: how a target object is shown to the object camera (section 5.5.3)."""
        self.set_down([index], OBJECT_SCENE, [(0.0, 0.0, float(rng.uniform(-np.pi, np.pi)))])

    def set_down(self, indices, scene: str, poses_xya, quaternions=None) -> None:
        """Put objects upright at planar poses ``(x, y, yaw)`` of ``scene``'s frame (metres,
        radians), just above its floor, and let them settle. The demonstrations of
        pick-and-place (section 6.4) are made this way: the simulator stands in for the
        person who sets the goal.

        ``quaternions`` (one (w, x, y, z) per object, or None: upright): the orientation to
        set each object down in before its yaw, e.g. the one it rests in elsewhere, so that it
        comes to rest on the same face turned by ``yaw`` about the vertical."""
        origin = self.layout.bin_origin(scene)
        bases = [None] * len(indices) if quaternions is None else quaternions
        for index, (x, y, yaw), base in zip(indices, poses_xya, bases, strict=True):
            quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
            rotation = np.eye(3)  # upright: a turn about z leaves the vertical extent as is
            if base is not None:
                turned = np.empty(4)
                mujoco.mju_mulQuat(turned, quat, np.asarray(base, dtype=float))
                quat = turned / np.linalg.norm(turned)
                flat = np.empty(9)
                mujoco.mju_quat2Mat(flat, quat)
                rotation = flat.reshape(3, 3)
            lo, _ = self.object_extents(index, rotation)
            adr = self._object_qpos[index]
            self.data.qpos[adr : adr + 7] = [
                origin[0] + x,
                origin[1] + y,
                origin[2] - lo[2] + ARRANGE_LIFT_M,
                *quat,
            ]
            self.data.qvel[self._object_dof[index] : self._object_dof[index] + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.settle()

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
