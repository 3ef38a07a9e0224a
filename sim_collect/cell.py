"""The simulated cell's physics: the MuJoCo model and data, gripper control and sensing.

:class:`Cell` owns one compiled scene (:mod:`sim_collect.scene`). It steps the physics with
the Ruckig controller of :mod:`sim_collect.motion` in the loop, reads the wrist force sensor
and finger width, renders the top-down cameras, drops objects into bins and watches MuJoCo's
warning counters for instabilities. State is addressed by name, never by raw index.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.geometry import OrthographicCamera, Pose
from sim_collect.config import CellConfig
from sim_collect.motion import KinematicLimits, OnlineTrajectory
from sim_collect.objects import ObjectSpec
from sim_collect.scene import (
    FINGER_JOINTS,
    GRIPPER_GROUP,
    GRIPPER_JOINTS,
    HAND_BODY,
    PARKING_Z_M,
    SCENES,
    WRIST_FORCE_SENSOR,
    WRIST_SITE,
    SceneLayout,
    build_scene,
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
REST_SPEED_MPS = 0.01
DROP_LAYER_S = 0.25
"""Objects slower than this (linear) count as settled."""


@dataclass(frozen=True)
class MotionOutcome:
    """How a commanded motion ended: simulated duration and whether a force stopped it."""

    duration_s: float
    force_stop: bool
    peak_force_n: float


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
        self._joint_qpos = np.array([m.joint(j).qposadr[0] for j in GRIPPER_JOINTS])
        self._joint_dof = np.array([m.joint(j).dofadr[0] for j in GRIPPER_JOINTS])
        self._finger_qpos = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._act = np.array([m.actuator(j).id for j in GRIPPER_JOINTS])
        self._finger_act = np.array([m.actuator(j).id for j in FINGER_JOINTS])
        self._kv_over_kp = np.array(
            [-m.actuator_biasprm[i, 2] / m.actuator_gainprm[i, 0] for i in self._act]
        )
        self._force_adr = m.sensor(WRIST_FORCE_SENSOR).adr[0]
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
            ("translation",) * 3 + ("rotation",), config.dynamics_factor
        )
        self.guarded_limits = self.limits.with_max_velocity(
            config.guarded_speed_mps, TRANSLATION_DOFS
        )
        home = self.layout.home_pose(SCENES[0])
        self.data.qpos[self._joint_qpos] = home
        self.data.qpos[self._finger_qpos] = max(config.grasp_widths_m) / 2
        self.trajectory = OnlineTrajectory(home, config.timestep_s)
        self.finger_target_m = max(config.grasp_widths_m) / 2
        self._finger_command_m = self.finger_target_m
        self._apply_controls()
        mujoco.mj_forward(self.model, self.data)
        self._renderer: mujoco.Renderer | None = None
        self.camera = OrthographicCamera(
            width_px=round(
                (config.bin_inner_m[0] + 2 * config.camera_margin_m) / config.pixel_size_m
            ),
            height_px=round(
                (config.bin_inner_m[1] + 2 * config.camera_margin_m) / config.pixel_size_m
            ),
            pixel_size_m=config.pixel_size_m,
            height_m=config.camera_height_m,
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

    # --- gripper sensing ---------------------------------------------------------------

    def gripper_position(self) -> np.ndarray:
        """Measured (x, y, z, yaw) of the TCP in the world frame, shape (4,)."""
        return self.data.qpos[self._joint_qpos].copy()

    def gripper_width(self) -> float:
        """Measured opening between the finger pads, metres."""
        return float(self.data.qpos[self._finger_qpos].sum())

    def wrist_force(self) -> np.ndarray:
        """External force on the hand in the world frame (3,), newtons.

        The site force sensor measures what the arm exerts on the hand; its static part
        (the hand's weight) and the inertial part of the commanded acceleration are removed.
        """
        reading = self.data.sensordata[self._force_adr : self._force_adr + 3]
        rotation = self.data.site_xmat[self._wrist_site].reshape(3, 3)
        exerted = rotation @ reading
        gravity = self.model.opt.gravity
        accel = self.trajectory.acceleration[:3]
        return -(exerted - self._hand_mass * (accel - gravity))

    def wrist_force_magnitude(self) -> float:
        return float(np.linalg.norm(self.wrist_force()))

    # --- motions -----------------------------------------------------------------------

    def world_target(self, scene: str, pose: Pose) -> np.ndarray:
        """Joint target (x, y, z, yaw) for a bin-frame pose, yaw unwrapped near the current."""
        origin = self.layout.bin_origin(scene)
        yaw_now = self.trajectory.position[3]
        # The jaws are symmetric under pi: take the equivalent yaw in [-pi, pi] nearest now.
        candidates = [c for c in (pose.a - np.pi, pose.a, pose.a + np.pi) if abs(c) <= np.pi]
        yaw = min(candidates, key=lambda c: abs(c - yaw_now))
        return np.array([origin[0] + pose.x, origin[1] + pose.y, origin[2] + pose.z, yaw])

    def move(
        self,
        target: np.ndarray,
        *,
        guard_force_n: float | None = None,
        max_time_s: float = 10.0,
    ) -> MotionOutcome:
        """Run a Ruckig motion to ``target`` (x, y, z, yaw); a guarded one stops on force.

        A guarded motion (``guard_force_n`` set) runs at the guarded speed; on a wrist force
        above ``guard_force_n`` the trajectory brakes at once (velocity interface) and the
        gripper retracts ``retract_m`` along +z from where the stop triggered (section 5.1.1).
        """
        start = self.time_s
        guarded = guard_force_n is not None
        limits = self.guarded_limits if guarded else self.limits
        self.trajectory.move_to(target, limits)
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
            self._brake_and_retract(self.gripper_position()[2], max_time_s)
        return MotionOutcome(self.time_s - start, force_stop, peak)

    def _brake_and_retract(self, contact_z: float, max_time_s: float) -> None:
        """Brake, then back off to ``retract_m`` above where the force stop triggered."""
        self.trajectory.brake(self.guarded_limits)
        start = self.time_s
        while not self.trajectory.done and self.time_s - start < max_time_s:
            self.step()
        retract = self.trajectory.position.copy()
        retract[2] = contact_z + self.config.retract_m
        self.trajectory.move_to(retract, self.guarded_limits)
        while not self.trajectory.done and self.time_s - start < max_time_s:
            self.step()

    def actuate_fingers(self, width_m: float, max_time_s: float = 2.0) -> float:
        """Drive the fingers to an opening; stop early once they stall on an object.

        Returns the simulated duration in seconds.
        """
        self.finger_target_m = float(np.clip(width_m / 2, 0.0, 0.0435))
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
        """For each object, the bin whose inner box holds its centre, or None."""
        positions = self.object_positions()
        result: list[str | None] = []
        length, width, depth = self.config.bin_inner_m
        for p in positions:
            found = None
            for scene in SCENES:
                local = p - self.layout.bin_origin(scene)
                inside = abs(local[0]) <= length / 2 and abs(local[1]) <= width / 2
                if inside and -0.01 <= local[2] <= depth + 0.05:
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

    def render(self, scene: str, color: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Top-down images of a bin: depth (H, W) float32 metres and colour (H, W, 3) uint8.

        Neither the gripper nor any site marker is rendered (the arm is out of the camera's
        view when it takes an image); the depth is the orthographic distance along the
        viewing axis.
        """
        if self._renderer is None:
            self._renderer = mujoco.Renderer(
                self.model, height=self.camera.height_px, width=self.camera.width_px
            )
            self._scene_option = mujoco.MjvOption()
            self._scene_option.geomgroup[GRIPPER_GROUP] = 0
            # Sites are markers, not surfaces: a camera must not see them.
            self._scene_option.sitegroup[:] = 0
        renderer = self._renderer
        camera = f"camera_{scene}"
        renderer.update_scene(self.data, camera=camera, scene_option=self._scene_option)
        renderer.enable_depth_rendering()
        depth = renderer.render().astype(np.float32)
        renderer.disable_depth_rendering()
        rgb = renderer.render().copy() if color else None
        return depth, rgb

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
