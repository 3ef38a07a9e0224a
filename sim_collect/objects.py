"""Named object sets: what the cell drops into its bins (issue: the cell, thesis section 4.3).

An object is a rigid body made of one or more MuJoCo primitive geoms (or one convex mesh).
Every object set is a function ``(rng) -> ObjectSpec`` in :data:`OBJECT_SETS`; sizes are in
metres, masses follow from a randomised density, and friction and colour are randomised too.

* ``primitives``: the training set: cubes, cylinders, spheres and cuboids of 2-6 cm.
* ``blocks``: wooden cubes and cylinders, the training set of the shifting experiments
  (section 5.4.3, Fig. 5.30): cubes of 3-5.5 cm edge, cylinders of 1.5-2.75 cm radius and
  3-6 cm height.
* ``place_blocks``: the training set of pick-and-place (section 6.7.1): cubes, cuboids and
  cylinders of 2.5-5 cm.
* ``screws``: long thin compound shapes (a shaft with a head).
* ``unknown_shapes``: held out: L and T shapes, flat plates, rings and tall bottles.
* ``unknown_hulls``: held out: random convex hulls.

Semantic grasping (section 5.5.3, Fig. 5.34) needs object *classes*: every object of the sets
below carries an ``object_class`` and all instances of a class share shape and colour (sizes
vary by up to 10 %):

* ``semantic``: the trained classes, which differ in shape and colour (Fig. 5.34a).
* ``colored_cubes``: cubes of one size that differ only in colour (Fig. 5.34b).
* ``semantic_unknown``: held-out classes of other shapes and colours (Fig. 5.34c).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

DENSITY_RANGE_KG_M3 = (300.0, 1200.0)
FRICTION_RANGE = (0.6, 1.0)

PALETTE = np.array(
    [
        (0.85, 0.15, 0.15),
        (0.15, 0.6, 0.2),
        (0.15, 0.3, 0.85),
        (0.95, 0.8, 0.1),
        (0.9, 0.45, 0.1),
        (0.6, 0.2, 0.7),
        (0.1, 0.7, 0.75),
        (0.95, 0.95, 0.95),
        (0.2, 0.2, 0.2),
    ]
)


@dataclass(frozen=True)
class GeomPart:
    """One collision/visual geom of an object, in the object's body frame (metres).

    ``kind`` is a MuJoCo geom type name (``box``, ``cylinder``, ``sphere``,
    ``mesh``); ``size`` follows MuJoCo's half-size convention; ``vertices`` (N, 3) only for
    meshes (MuJoCo uses their convex hull).
    """

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    vertices: tuple[tuple[float, float, float], ...] = field(default=())


@dataclass(frozen=True)
class ObjectSpec:
    """A sampled object: shape, physical parameters and colour."""

    object_set: str
    shape: str
    parts: tuple[GeomPart, ...]
    density_kg_m3: float
    friction: float
    rgba: tuple[float, float, float, float]
    bounding_radius_m: float
    """Radius of a sphere about the body origin that contains every part."""
    object_class: str = ""
    """Class of the object in the semantic sets (e.g. ``"red_cube"``), else empty."""

    @property
    def volume_m3(self) -> float:
        """Solid volume (overlaps of parts counted twice; a mesh counts half its box)."""
        return float(sum(_part_volume(p) for p in self.parts))


def _part_volume(part: GeomPart) -> float:
    if part.kind == "box":
        return 8.0 * math.prod(part.size)
    if part.kind == "sphere":
        return 4.0 / 3.0 * math.pi * part.size[0] ** 3
    if part.kind == "cylinder":
        return math.pi * part.size[0] ** 2 * 2.0 * part.size[1]
    if part.kind == "mesh":
        vertices = np.asarray(part.vertices)
        return 0.5 * float(np.prod(vertices.max(axis=0) - vertices.min(axis=0)))
    raise ValueError(f"unknown geom kind {part.kind!r}")


def _part_radius(part: GeomPart) -> float:
    """Radius of a sphere about the part's own origin that contains it."""
    if part.kind == "box":
        return float(np.linalg.norm(part.size))
    if part.kind == "sphere":
        return part.size[0]
    if part.kind == "cylinder":
        return math.hypot(part.size[0], part.size[1])
    if part.kind == "mesh":
        return float(np.max(np.linalg.norm(np.asarray(part.vertices), axis=1)))
    raise ValueError(f"unknown geom kind {part.kind!r}")


def _colour(rng: np.random.Generator) -> tuple[float, float, float, float]:
    base = PALETTE[rng.integers(len(PALETTE))]
    jitter = np.clip(base + rng.uniform(-0.05, 0.05, 3), 0.0, 1.0)
    return (*map(float, jitter), 1.0)


def _finish(object_set: str, shape: str, parts: list[GeomPart], rng) -> ObjectSpec:
    radius = max(float(np.linalg.norm(p.pos)) + _part_radius(p) for p in parts)
    return ObjectSpec(
        object_set=object_set,
        shape=shape,
        parts=tuple(parts),
        density_kg_m3=float(rng.uniform(*DENSITY_RANGE_KG_M3)),
        friction=float(rng.uniform(*FRICTION_RANGE)),
        rgba=_colour(rng),
        bounding_radius_m=radius,
    )


def _size(rng: np.random.Generator, lo: float = 0.02, hi: float = 0.06) -> float:
    return float(rng.uniform(lo, hi))


def sample_primitive(rng: np.random.Generator) -> ObjectSpec:
    """Cube, cylinder, sphere or cuboid with every dimension in 2-6 cm."""
    shape = ("cube", "cylinder", "sphere", "cuboid")[rng.integers(4)]
    if shape == "cube":
        h = _size(rng) / 2
        parts = [GeomPart("box", (h, h, h))]
    elif shape == "cylinder":
        parts = [GeomPart("cylinder", (_size(rng) / 2, _size(rng) / 2))]
    elif shape == "sphere":
        parts = [GeomPart("sphere", (_size(rng, 0.025, 0.055) / 2,))]
    else:
        parts = [GeomPart("box", (_size(rng) / 2, _size(rng) / 2, _size(rng) / 2))]
    return _finish("primitives", shape, parts, rng)


BLOCK_CUBE_EDGE_M = (0.03, 0.055)
BLOCK_CYLINDER_RADIUS_M = (0.015, 0.0275)
BLOCK_CYLINDER_HEIGHT_M = (0.03, 0.06)


def sample_block(rng: np.random.Generator) -> ObjectSpec:
    """A wooden block of the shifting experiments (section 5.4.3): a cube or a cylinder.

    Cubes have an edge of 3-5.5 cm; cylinders a radius of 1.5-2.75 cm and a height of 3-6 cm.
    """
    if rng.integers(2) == 0:
        h = _size(rng, *BLOCK_CUBE_EDGE_M) / 2
        return _finish("blocks", "cube", [GeomPart("box", (h, h, h))], rng)
    radius = float(rng.uniform(*BLOCK_CYLINDER_RADIUS_M))
    half_height = _size(rng, *BLOCK_CYLINDER_HEIGHT_M) / 2
    return _finish("blocks", "cylinder", [GeomPart("cylinder", (radius, half_height))], rng)


PLACE_BLOCK_SIZE_M = (0.025, 0.05)


def sample_place_block(rng: np.random.Generator) -> ObjectSpec:
    """A wooden primitive shape of the pick-and-place experiments (section 6.7.1: "side
    lengths of about 4 cm"): a cube, a cuboid (bar) or an upright cylinder, every dimension
    2.5-5 cm; no spheres, which roll off where they are set down."""
    shape = ("cube", "cuboid", "cylinder")[rng.integers(3)]
    if shape == "cube":
        h = _size(rng, *PLACE_BLOCK_SIZE_M) / 2
        parts = [GeomPart("box", (h, h, h))]
    elif shape == "cuboid":
        parts = [GeomPart("box", tuple(_size(rng, *PLACE_BLOCK_SIZE_M) / 2 for _ in range(3)))]
    else:
        parts = [GeomPart("cylinder", (_size(rng, *PLACE_BLOCK_SIZE_M) / 2, _size(rng) / 2))]
    return _finish("place_blocks", shape, parts, rng)


def sample_screw(rng: np.random.Generator) -> ObjectSpec:
    """A long thin shaft (4-9 cm, 3-6 mm radius) with a wider flat head."""
    shaft_r = float(rng.uniform(0.003, 0.006))
    shaft_half = float(rng.uniform(0.02, 0.045))
    head_r = float(rng.uniform(2.0, 3.0)) * shaft_r
    head_half = float(rng.uniform(0.002, 0.004))
    parts = [
        GeomPart("cylinder", (shaft_r, shaft_half)),
        GeomPart("cylinder", (head_r, head_half), pos=(0.0, 0.0, shaft_half + head_half)),
    ]
    return _finish("screws", "screw", parts, rng)


def _rotx_quat(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)


def _rotz_quat(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def sample_unknown_shape(rng: np.random.Generator) -> ObjectSpec:
    """Held-out shapes: L, T, flat plate, ring, tall bottle."""
    shape = ("l_shape", "t_shape", "plate", "ring", "bottle")[rng.integers(5)]
    t = float(rng.uniform(0.008, 0.015))  # bar half-thickness
    if shape in ("l_shape", "t_shape"):
        a = _size(rng, 0.04, 0.07) / 2
        b = _size(rng, 0.03, 0.06) / 2
        stem_x = -a + t if shape == "l_shape" else 0.0
        parts = [
            GeomPart("box", (a, t, t)),
            GeomPart("box", (t, b, t), pos=(stem_x, -b - t, 0.0)),
        ]
    elif shape == "plate":
        parts = [GeomPart("box", (_size(rng, 0.04, 0.08) / 2, _size(rng, 0.04, 0.07) / 2, t * 0.6))]
    elif shape == "ring":
        radius = float(rng.uniform(0.02, 0.03))
        n = 8
        seg_half = radius * math.tan(math.pi / n) + 0.002
        parts = [
            GeomPart(
                "box",
                (t * 0.6, seg_half, t * 0.8),
                pos=(
                    radius * math.cos(k * 2 * math.pi / n),
                    radius * math.sin(k * 2 * math.pi / n),
                    0,
                ),
                quat=_rotz_quat(k * 2 * math.pi / n),
            )
            for k in range(n)
        ]
    else:
        r = float(rng.uniform(0.018, 0.028))
        h = float(rng.uniform(0.04, 0.06))
        neck_r = r * 0.45
        parts = [
            GeomPart("cylinder", (r, h)),
            GeomPart("cylinder", (neck_r, 0.015), pos=(0.0, 0.0, h + 0.015)),
        ]
    return _finish("unknown_shapes", shape, parts, rng)


def sample_convex_hull(rng: np.random.Generator) -> ObjectSpec:
    """A random convex hull of 8-16 points inside an ellipsoid of 2-6 cm axes."""
    n = int(rng.integers(8, 17))
    axes = rng.uniform(0.01, 0.03, 3)
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * axes * rng.uniform(0.7, 1.0, (n, 1))
    points -= points.mean(axis=0)
    vertices = tuple(tuple(map(float, p)) for p in points)
    parts = [GeomPart("mesh", (), vertices=vertices)]
    return _finish("unknown_hulls", "convex_hull", parts, rng)


@dataclass(frozen=True)
class ObjectClass:
    """A class of the semantic sets: parts of a nominal size and one colour (RGB in [0, 1])."""

    parts: tuple[GeomPart, ...]
    rgb: tuple[float, float, float]


def _box(x: float, y: float, z: float) -> GeomPart:
    """A box of full edge lengths x, y, z (metres)."""
    return GeomPart("box", (x / 2, y / 2, z / 2))


def _cylinder(radius: float, height: float) -> GeomPart:
    return GeomPart("cylinder", (radius, height / 2))


SIZE_VARIATION = 0.1
"""Instances of a class are scaled by a factor in [1 - v, 1 + v]."""

SEMANTIC_CLASSES: dict[str, dict[str, ObjectClass]] = {
    "semantic": {
        "red_cube": ObjectClass((_box(0.04, 0.04, 0.04),), (0.85, 0.15, 0.15)),
        "green_cylinder": ObjectClass((_cylinder(0.015, 0.045),), (0.15, 0.6, 0.2)),
        "blue_sphere": ObjectClass((GeomPart("sphere", (0.02,)),), (0.15, 0.3, 0.85)),
        "yellow_cuboid": ObjectClass((_box(0.06, 0.03, 0.025),), (0.95, 0.8, 0.1)),
        "orange_disk": ObjectClass((_cylinder(0.025, 0.015),), (0.9, 0.45, 0.1)),
        "purple_bar": ObjectClass((_box(0.07, 0.02, 0.02),), (0.6, 0.2, 0.7)),
        "white_cube": ObjectClass((_box(0.025, 0.025, 0.025),), (0.95, 0.95, 0.95)),
        "teal_tall_cylinder": ObjectClass((_cylinder(0.012, 0.06),), (0.1, 0.7, 0.75)),
    },
    "colored_cubes": {
        f"{name}_cube": ObjectClass((_box(0.035, 0.035, 0.035),), rgb)
        for name, rgb in (
            ("red", (0.85, 0.15, 0.15)),
            ("green", (0.15, 0.6, 0.2)),
            ("blue", (0.15, 0.3, 0.85)),
            ("yellow", (0.95, 0.8, 0.1)),
            ("orange", (0.9, 0.45, 0.1)),
            ("purple", (0.6, 0.2, 0.7)),
        )
    },
    "semantic_unknown": {
        "pink_l_shape": ObjectClass(
            (_box(0.06, 0.02, 0.02), GeomPart("box", (0.01, 0.02, 0.01), pos=(0.02, 0.03, 0.0))),
            (0.95, 0.5, 0.7),
        ),
        "grey_plate": ObjectClass((_box(0.06, 0.05, 0.012),), (0.55, 0.55, 0.55)),
        "brown_tall_cuboid": ObjectClass((_box(0.03, 0.03, 0.06),), (0.5, 0.3, 0.15)),
        "lime_sphere": ObjectClass((GeomPart("sphere", (0.025,)),), (0.6, 0.9, 0.2)),
        "navy_disk": ObjectClass((_cylinder(0.03, 0.02),), (0.1, 0.15, 0.45)),
        "black_bar": ObjectClass((_box(0.08, 0.025, 0.015),), (0.2, 0.2, 0.2)),
    },
}
"""Object set -> class name -> class."""


def _scaled(part: GeomPart, scale: float) -> GeomPart:
    return GeomPart(
        part.kind, tuple(v * scale for v in part.size), tuple(v * scale for v in part.pos)
    )


def sample_of_class(object_set: str, name: str, rng: np.random.Generator) -> ObjectSpec:
    """An instance of class ``name`` of a semantic set: its shape scaled by up to 10 %, its
    colour jittered by up to 0.03 per channel."""
    if object_set not in SEMANTIC_CLASSES or name not in SEMANTIC_CLASSES[object_set]:
        raise ValueError(f"no class {name!r} in the semantic object set {object_set!r}")
    cls = SEMANTIC_CLASSES[object_set][name]
    scale = float(rng.uniform(1 - SIZE_VARIATION, 1 + SIZE_VARIATION))
    parts = [_scaled(p, scale) for p in cls.parts]
    spec = _finish(object_set, name, parts, rng)
    rgb = np.clip(np.asarray(cls.rgb) + rng.uniform(-0.03, 0.03, 3), 0.0, 1.0)
    return replace(spec, rgba=(*map(float, rgb), 1.0), object_class=name)


def _semantic_sampler(object_set: str) -> Callable[[np.random.Generator], ObjectSpec]:
    names = sorted(SEMANTIC_CLASSES[object_set])

    def sample(rng: np.random.Generator) -> ObjectSpec:
        return sample_of_class(object_set, names[rng.integers(len(names))], rng)

    sample.__doc__ = f"An object of a random class of the {object_set!r} set."
    return sample


OBJECT_SETS: dict[str, Callable[[np.random.Generator], ObjectSpec]] = {
    "primitives": sample_primitive,
    "blocks": sample_block,
    "place_blocks": sample_place_block,
    "screws": sample_screw,
    "unknown_shapes": sample_unknown_shape,
    "unknown_hulls": sample_convex_hull,
    **{name: _semantic_sampler(name) for name in SEMANTIC_CLASSES},
}
"""Object set name (as used in params and on the command line) -> sampler."""


def sample_objects(object_set: str, count: int, rng: np.random.Generator) -> list[ObjectSpec]:
    """``count`` objects of the named set. Raises ValueError for an unknown set name."""
    if object_set not in OBJECT_SETS:
        known = ", ".join(sorted(OBJECT_SETS))
        raise ValueError(f"unknown object set {object_set!r}; known sets: {known}")
    sampler = OBJECT_SETS[object_set]
    return [sampler(rng) for _ in range(count)]


MEAN_VOLUME_SAMPLES = 1000
"""Objects that :func:`mean_volume_m3` averages over."""


def mean_volume_m3(object_set: str) -> float:
    """Mean solid volume (m^3) of an object of the set, over :data:`MEAN_VOLUME_SAMPLES`
    objects of a fixed seed (so the same for every call)."""
    objects = sample_objects(object_set, MEAN_VOLUME_SAMPLES, np.random.default_rng(0))
    return float(np.mean([o.volume_m3 for o in objects]))
