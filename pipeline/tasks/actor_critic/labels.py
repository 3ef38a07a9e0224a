"""The labels of the 6-DoF actor-critic (thesis section 5.3.2): grasp and behaviour-cloning rewards.

Every row is one window and one non-planar action for the critic: the image of tuple row
``index`` cropped at the planar pose ``(pose_x, pose_y, pose_a)``, the executed primitive and
the action ``(dz_m, b, c)`` of :mod:`pipeline.tasks.actor_critic.losses` (``dz_m`` the TCP height
above the planar height rule's z at that pose, :func:`pipeline.grasp_height.action_height`), with
the rewards it has, each 0, 1 or null (no such label):

* ``grasp_reward``, r_g of eq. 5.5, on every executed grasp: 1 if it was filed. With
  ``collision_as_failure`` (5.3.3's default mode, "collisions as failures") a grasp whose
  approach the force sensor stopped is a failure at its target, and the pose where it
  stopped (``executed_pose_*``, "the pose just above the collision") is an extra row with the
  grasp's outcome: it is where the fingers closed.
* ``cloning_reward``, r_b of eq. 5.6: 1 on a demonstration (a grasp of the ``"demonstrator"``
  policy, :mod:`sim_collect.demonstrator`, filed without a force stop), 0 on samples of the
  negative noise distribution drawn for each demonstration: ``uniform_noise`` rows uniform
  over the whole action space "constrained by the size of the bin" (window centres over the
  bin's floor, ``bin_size_m``; any rotation, primitive and action) and ``pose_noise`` rows
  at the demonstration's planar pose and primitive with a uniform ``(dz, b, c)``
  (:func:`pipeline.tasks.actor_critic.losses.noise_actions`), "so the noise distribution focuses on
  the output of the actor". A third kind, ``component_noise`` (not in the thesis), keeps the
  demonstration's planar pose, primitive and action but for one component, drawn uniform over
  its limits (the components taken in turn, dz, b, c): with all three redrawn at once nearly
  every pose-noise row differs from its demonstration in dz or c, so the critic can tell them
  apart without ever reading b (measured on round 1's critic: r_b 0.01 / 0.32 / 0.02 over
  c = -0.5 / 0 / 0.5, but 0.24 / 0.31 / 0.22 over b), and the actor is then free in b.

Unlike the thesis' human demonstrations, the simulated ones were executed, so they also carry
r_g = 1. Rows flagged unstable or with a pose error and excluded episodes are left out, as for
every label. The depth images of the labelled grasps are decoded once, for the height rule.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.config import load_config
from pipeline.exclusions import Exclusions
from pipeline.geometry import DEFAULT_BIN_INNER_M, NUM_ROTATIONS, rotation_index_to_angle
from pipeline.grasp_height import action_height
from pipeline.labels import flagged, read_label_tuples, read_labels, write_labels
from pipeline.schema import camera_of, decode_depth_png
from pipeline.tasks.actor_critic.losses import ACTION_LIMITS, noise_actions

KIND = "actor_critic"
VERSION = "1.0"
DEMONSTRATOR_POLICY = "demonstrator"
"""The policy whose successful grasps are demonstrations (:mod:`sim_collect.demonstrator`)."""

ACTOR_CRITIC_LABEL_SCHEMA = pa.schema(
    [
        pa.field("index", pa.int64(), nullable=False),
        pa.field("episode_index", pa.int64(), nullable=False),
        pa.field("round", pa.int64(), nullable=False),
        pa.field("primitive_index", pa.int32(), nullable=False),
        pa.field("pose_x", pa.float64(), nullable=False),
        pa.field("pose_y", pa.float64(), nullable=False),
        pa.field("pose_a", pa.float64(), nullable=False),
        pa.field("dz_m", pa.float64(), nullable=False),
        pa.field("b", pa.float64(), nullable=False),
        pa.field("c", pa.float64(), nullable=False),
        pa.field("grasp_reward", pa.float64()),
        pa.field("cloning_reward", pa.float64()),
        pa.field("sample", pa.string(), nullable=False),
    ]
)
"""Columns of ``data/labels/actor_critic.parquet``: ``index`` the tuple row whose image is
cropped, the window's planar pose (bin frame, metres, radians), the action, the rewards (null:
none) and what made the row (:data:`SAMPLES`)."""
SAMPLES = ("executed", "collision_stop", "uniform_noise", "pose_noise", "component_noise")

TUPLE_COLUMNS = [
    "index",
    "episode_index",
    "round",
    "policy",
    "primitive",
    "primitive_index",
    "pose_x",
    "pose_y",
    "pose_z",
    "pose_a",
    "pose_b",
    "pose_c",
    "gripper_width_m",
    "grasp_success",
    "collision",
    "flags",
    "executed_pose_x",
    "executed_pose_y",
    "executed_pose_z",
    "pixel_size_m",
    "camera_height_m",
    "image_width",
    "image_height",
    "depth_before",
]


@dataclass(frozen=True)
class ActorCriticLabelConfig:
    """Params section ``label_actor_critic``."""

    collision_as_failure: bool = True
    """5.3.3's "collisions as failures" (with the extra row where the approach stopped)."""
    uniform_noise: int = 2
    """Negatives of eq. 5.6 uniform over the action space, per demonstration."""
    pose_noise: int = 2
    """Negatives of eq. 5.6 at the demonstration's planar pose, per demonstration."""
    component_noise: int = 0
    """Negatives at the demonstration's planar pose with one action component redrawn, per
    demonstration (the components in turn: dz, b, c, dz, ...)."""
    bin_size_m: tuple[float, float, float] = DEFAULT_BIN_INNER_M
    """Inner length, width, depth of the bin: the uniform noise's window centres lie over
    its floor."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("uniform_noise", "pose_noise", "component_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if len(self.bin_size_m) != 3 or min(self.bin_size_m) <= 0:
            raise ValueError(f"bin_size_m must be 3 positive sizes, got {self.bin_size_m}")

    @classmethod
    def from_dict(cls, d: dict) -> ActorCriticLabelConfig:
        return load_config(cls, d, "label_actor_critic")


def _rule_heights(grasps: pl.DataFrame, x: str, y: str) -> np.ndarray:
    """(N,) the planar height rule's z at each row's (x, y, pose_a) on its image (metres)."""
    out = np.empty(grasps.height)
    for k, row in enumerate(grasps.iter_rows(named=True)):
        depth = decode_depth_png(row["depth_before"])
        out[k] = action_height(
            depth, camera_of(row), row[x], row[y], row["pose_a"], row["gripper_width_m"]
        )
    return out


def _action_rows(
    grasps: pl.DataFrame, dz: np.ndarray, x: str, y: str, sample: str, **rewards: pl.Expr
) -> pl.DataFrame:
    limit = ACTION_LIMITS[0]
    return grasps.select(
        "index",
        "episode_index",
        "round",
        "primitive_index",
        pl.col(x).alias("pose_x"),
        pl.col(y).alias("pose_y"),
        "pose_a",
        pl.Series("dz_m", np.clip(dz, -limit, limit)),
        pl.col("pose_b").alias("b"),
        pl.col("pose_c").alias("c"),
        rewards.get("grasp_reward", pl.lit(None, pl.Float64)).alias("grasp_reward"),
        rewards.get("cloning_reward", pl.lit(None, pl.Float64)).alias("cloning_reward"),
        pl.lit(sample).alias("sample"),
    )


def _noise_rows(
    demos: pl.DataFrame, config: ActorCriticLabelConfig, num_primitives: int
) -> list[pl.DataFrame]:
    """The negatives of eq. 5.6 for the demonstrations ``demos``, both distributions."""
    rng = np.random.default_rng([config.seed, 56])
    frames = []
    for sample, count in (
        ("pose_noise", config.pose_noise),
        ("uniform_noise", config.uniform_noise),
    ):
        if count == 0 or demos.height == 0:
            continue
        base = pl.concat([demos] * count)
        n = base.height
        actions = noise_actions(n, rng)
        primitive = base["primitive_index"].to_numpy()
        x, y, a = (base[c].to_numpy() for c in ("pose_x", "pose_y", "pose_a"))
        if sample == "uniform_noise":
            # Window centres over the bin's floor (the bin frame's origin is its centre).
            x = rng.uniform(-0.5, 0.5, n) * config.bin_size_m[0]
            y = rng.uniform(-0.5, 0.5, n) * config.bin_size_m[1]
            rotations = rng.integers(NUM_ROTATIONS, size=n)
            a = np.array([rotation_index_to_angle(int(r), NUM_ROTATIONS) for r in rotations])
            primitive = rng.integers(num_primitives, size=n)
        frames.append(
            pl.DataFrame(
                {
                    "index": base["index"],
                    "episode_index": base["episode_index"],
                    "round": base["round"],
                    "primitive_index": pl.Series(primitive, dtype=pl.Int32),
                    "pose_x": x,
                    "pose_y": y,
                    "pose_a": a,
                    "dz_m": actions[:, 0],
                    "b": actions[:, 1],
                    "c": actions[:, 2],
                    "grasp_reward": pl.Series([None] * n, dtype=pl.Float64),
                    "cloning_reward": np.zeros(n),
                    "sample": [sample] * n,
                }
            )
        )
    return frames


def _component_noise_rows(demos: pl.DataFrame, config: ActorCriticLabelConfig) -> pl.DataFrame:
    """``component_noise`` rows of the demonstrations' action rows ``demos`` (the executed
    rows with r_b = 1): each copy redraws one component uniform over :data:`ACTION_LIMITS`."""
    rng = np.random.default_rng([config.seed, 57])
    copies = []
    for k in range(config.component_noise):
        component = ("dz_m", "b", "c")[k % 3]
        limit = ACTION_LIMITS[k % 3]
        copies.append(
            demos.with_columns(
                pl.Series(component, rng.uniform(-limit, limit, demos.height)),
                grasp_reward=pl.lit(None, pl.Float64),
                cloning_reward=pl.lit(0.0),
                sample=pl.lit("component_noise"),
            )
        )
    return pl.concat(copies)


def actor_critic_labels(
    tuples: pa.Table, config: ActorCriticLabelConfig, num_primitives: int
) -> tuple[pa.Table, dict]:
    """Tuple rows (at least :data:`TUPLE_COLUMNS`) -> an :data:`ACTOR_CRITIC_LABEL_SCHEMA`
    table sorted by ``index`` (noise rows after the executed ones of their image), and counts.

    ``num_primitives``: the network's grasp primitives (the uniform noise draws among them).
    """
    frame = pl.from_arrow(tuples.select(TUPLE_COLUMNS))
    grasps = frame.filter(pl.col("primitive").str.starts_with("grasp") & ~flagged())
    if (grasps["primitive_index"] < 0).any() or (grasps["primitive_index"] >= num_primitives).any():
        raise ValueError(f"grasp tuples with a primitive_index outside [0, {num_primitives})")
    success = pl.col("grasp_success")
    stopped = pl.col("collision") if config.collision_as_failure else pl.lit(False)
    # A demonstration is filed without a force stop (:mod:`sim_collect.demonstrator`).
    demonstrated = (pl.col("policy") == DEMONSTRATOR_POLICY) & success & ~pl.col("collision")
    executed = _action_rows(
        grasps,
        grasps["pose_z"].to_numpy() - _rule_heights(grasps, "pose_x", "pose_y"),
        "pose_x",
        "pose_y",
        "executed",
        grasp_reward=(success & ~stopped).cast(pl.Float64),
        cloning_reward=pl.when(demonstrated).then(1.0).otherwise(None),
    )
    frames = [executed]
    if config.collision_as_failure:
        stops = grasps.filter(pl.col("collision") & pl.col("executed_pose_z").is_not_null())
        frames.append(
            _action_rows(
                stops,
                stops["executed_pose_z"].to_numpy()
                - _rule_heights(stops, "executed_pose_x", "executed_pose_y"),
                "executed_pose_x",
                "executed_pose_y",
                "collision_stop",
                grasp_reward=success.cast(pl.Float64),
            )
        )
    demos = grasps.filter(demonstrated)
    frames += _noise_rows(demos, config, num_primitives)
    if config.component_noise and demos.height:
        frames.append(
            _component_noise_rows(executed.filter(pl.col("cloning_reward") == 1.0), config)
        )
    order = {name: k for k, name in enumerate(SAMPLES)}
    labels = (
        pl.concat(frames)
        .with_columns(_order=pl.col("sample").replace_strict(order, return_dtype=pl.Int8))
        .sort("index", "_order", maintain_order=True)
        .drop("_order")
    )
    dz = executed["dz_m"].to_numpy()
    counts = {
        "grasps": grasps.height,
        "demonstrations": demos.height,
        "collision_stops": int(labels["sample"].eq("collision_stop").sum()),
        "noise_rows": int(labels["sample"].str.ends_with("_noise").sum()),
        "dz_clipped": int(np.sum(np.abs(dz) >= ACTION_LIMITS[0])),
    }
    return labels.to_arrow().cast(ACTOR_CRITIC_LABEL_SCHEMA), counts


def write_actor_critic_labels(table: pa.Table, path: Path, config: ActorCriticLabelConfig) -> None:
    """Validate and write atomically; the options are stored in the file's metadata."""
    write_labels(table, path, ACTOR_CRITIC_LABEL_SCHEMA, KIND, VERSION, asdict(config))


def read_actor_critic_labels(path: Path) -> pa.Table:
    """Read and validate ``data/labels/actor_critic.parquet``."""
    return read_labels(path, ACTOR_CRITIC_LABEL_SCHEMA, KIND, VERSION)


def label_actor_critic(
    tuples_path: Path,
    out_path: Path,
    config: ActorCriticLabelConfig,
    num_primitives: int,
    exclusions: Exclusions | None = None,
) -> dict:
    """Label the grasp tuples of ``tuples_path`` outside ``exclusions``, write ``out_path``;
    returns a summary."""
    tuples, excluded = read_label_tuples(tuples_path, TUPLE_COLUMNS, exclusions)
    labels, counts = actor_critic_labels(tuples, config, num_primitives)
    write_actor_critic_labels(labels, out_path, config)
    frame = pl.from_arrow(labels)
    grasp = frame["grasp_reward"].drop_nulls()
    return {
        "tuples": tuples.num_rows,
        "excluded_episode_rows": excluded,
        **counts,
        "labels": labels.num_rows,
        "grasp_labels": grasp.len(),
        "grasp_success_rate": float(grasp.mean()) if grasp.len() else 0.0,
        "cloning_labels": int(frame["cloning_reward"].drop_nulls().len()),
    }
