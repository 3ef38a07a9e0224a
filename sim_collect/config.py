"""The cell's configuration: one frozen dataclass, loaded from ``params.yaml`` or the CLI.

Unknown keys fail loudly (:func:`CellConfig.from_dict`). Lengths are metres, times seconds,
forces newtons.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pipeline.config import load_config
from pipeline.geometry import DEFAULT_BIN_INNER_M, GRASP_WIDTHS_M, BinGeometry

FRANKA_CARTESIAN_LIMITS = {
    "translation": {"velocity": 1.7, "acceleration": 13.0, "jerk": 6500.0},
    "rotation": {"velocity": 2.5, "acceleration": 25.0, "jerk": 12500.0},
}
"""Franka Emika Panda Cartesian limits (m/s, m/s^2, m/s^3; rad/s, rad/s^2, rad/s^3)."""


FORCE_COMPENSATIONS = ("commanded", "measured")
"""Values of :attr:`CellConfig.force_compensation`."""


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines a simulated bin-picking cell and its self-supervised loop."""

    object_set: str = "primitives"
    """Name of the object set in :data:`sim_collect.objects.OBJECT_SETS`."""
    num_objects: int = 20
    """Objects in the cell (all start in the first bin)."""
    bin_inner_m: tuple[float, float, float] = DEFAULT_BIN_INNER_M
    """Inner length (x), width (y) and depth (z) of both bins."""
    bin_wall_m: float = 0.008
    """Thickness of the bin walls and floor."""
    bin_spacing_m: float = 0.30
    """Distance between the two bin centres along the world y axis."""
    max_fill_fraction: float = 0.5
    """The objects' solid volume may fill at most this fraction of one bin."""

    pixel_size_m: float = 0.0015625
    """Rendered pixel size (half the network's 3.125 mm, so convert can downsample by 2)."""
    camera_margin_m: float = 0.025
    """The camera sees this far beyond the bin's inner walls on every side."""
    camera_height_m: float = 0.40
    """Height of each top-down camera above its bin's floor."""
    render_color: bool = True
    """Also render and log colour images (depth is always logged)."""

    timestep_s: float = 0.002
    """Physics time step; the Ruckig controller runs at the same rate."""
    dynamics_factor: float = 0.32
    """Fraction of the Franka Cartesian limits used by free motions (thesis author: 0.32)."""
    guarded_speed_mps: float = 0.12
    """Speed of the guarded approach to a grasp, shift or place pose."""
    approach_distance_m: float = 0.06
    """The guarded approach starts this far above the action pose."""
    force_stop_n: float = 7.0
    """Wrist force that stops a guarded approach (thesis section 5.1.1: 7 N)."""
    shift_force_stop_n: float = 30.0
    """Wrist force that stops the sideways motion of a shift (thesis author's code: 14 N; the
    simulated contacts are stiffer: dragging a block out of a corner peaks at 10-22 N)."""
    shift_retract_m: float = 0.0
    """Where a shift whose descent was stopped by an object stays: 0 keeps the contact, so the
    sideways motion drags the object (the retract of a grasp would slide over it)."""
    retract_m: float = 0.001
    """Distance the gripper retracts after a force stop."""
    finger_speed_mps: float = 0.1
    """Speed of each finger (the opening changes at twice this rate)."""
    grasp_force_n: float = 30.0
    """Force limit of each finger when closing (Franka hand: 20-70 N continuous)."""
    detect_width_m: float = 0.003
    """An opening above this after closing means an object is between the fingers."""
    transfer_height_m: float = 0.08
    """Clearance of the fingertips above the bin walls while moving between bins."""
    settle_time_s: float = 1.5
    """Longest simulated time to let dropped objects come to rest."""
    switch_after_failures: int = 12
    """Switch bins after this many consecutive failed grasps (section 5.1.3)."""
    arrange_objects: bool = False
    """Start every grasping episode by arranging the bin's objects against walls, in corners
    and packed together (:meth:`Cell.arrange_objects`) instead of where they fell: the hard
    positions of the shifting experiments (section 5.4.3), so that the grasp model also
    learns where it cannot grasp."""
    shifts_per_episode: int = 10
    """Shifts before the shifting loop arranges its objects anew (section 5.4.1)."""
    grasp_widths_m: tuple[float, ...] = GRASP_WIDTHS_M
    """Pre-shaped gripper widths of the grasp primitives."""
    lateral_hinges: bool = False
    """Give the hand the lateral rotations b and c about the TCP (6-DoF grasping, thesis
    section 5.2): the gripper joints become (x, y, z, yaw, b, c) and a tilted primitive
    approaches along its finger axis. Without them b = c = 0 and the joints are (x, y, z,
    yaw)."""
    finger_length_m: float = 0.10
    """Length of the fingers from the fingertips to the palm. The default is longer than the
    bin is deep, so the palm clears the walls of a planar grasp (section 5.1); Table 5.2's
    *short* fingers are shorter than the bin is deep (e.g. 0.05)."""

    force_compensation: str = "commanded"
    """Which acceleration :meth:`Cell.wrist_force` takes the hand's inertia out with:
    ``"commanded"`` (the trajectory's, the chains' cell so far) or ``"measured"`` (an
    accelerometer at the wrist site). The hand's servos lag and overshoot the commanded
    acceleration: a guarded approach starting from rest on the 6-DoF cell read 7.7 N (the
    guard stops at 7) with no contact; the measured one reads only what touches the hand."""

    def __post_init__(self) -> None:
        if self.force_compensation not in FORCE_COMPENSATIONS:
            raise ValueError(
                f"force_compensation must be one of {FORCE_COMPENSATIONS}, "
                f"got {self.force_compensation!r}"
            )
        if self.num_objects < 0:
            raise ValueError(f"num_objects must be >= 0, got {self.num_objects}")
        if self.shifts_per_episode < 1:
            raise ValueError(f"shifts_per_episode must be >= 1, got {self.shifts_per_episode}")
        if not 0 < self.dynamics_factor <= 1:
            raise ValueError(f"dynamics_factor must be in (0, 1], got {self.dynamics_factor}")
        if self.camera_height_m <= self.bin_inner_m[2]:
            raise ValueError("camera_height_m must be above the bin walls")
        if any(not 0 < w <= 0.087 for w in self.grasp_widths_m):
            raise ValueError(
                f"grasp widths must be within the 0-87 mm stroke: {self.grasp_widths_m}"
            )
        if not 0.02 <= self.finger_length_m <= 0.2:
            raise ValueError(f"finger_length_m must be in [0.02, 0.2], got {self.finger_length_m}")
        BinGeometry(*self.bin_inner_m)

    @property
    def bin(self) -> BinGeometry:
        return BinGeometry(*self.bin_inner_m)

    @property
    def camera_size_px(self) -> tuple[int, int]:
        """(width, height) of the images: the bin plus ``camera_margin_m`` on every side,
        rounded up to an even number of pixels so that the network's twice larger pixels
        tile the image exactly."""

        def even_pixels(extent_m: float) -> int:
            n = math.ceil(extent_m / self.pixel_size_m - 1e-6)
            return n + n % 2

        margin = 2 * self.camera_margin_m
        return (
            even_pixels(self.bin_inner_m[0] + margin),
            even_pixels(self.bin_inner_m[1] + margin),
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> CellConfig:
        """Build from a mapping (e.g. a ``params.yaml`` section):
        :func:`pipeline.config.load_config`."""
        return load_config(cls, values, "cell")
