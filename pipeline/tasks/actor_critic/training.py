"""Training the 6-DoF actor-critic (thesis section 5.3.2) into a model folder.

:func:`train_actor_critic` joins the actor-critic labels (:mod:`pipeline.tasks.actor_critic.labels`)
with the tuples, crops the window at every labelled planar pose (each image decoded once) and
splits by episode. Then, as 5.3.2 trains them, consecutively:

1. the **critic** with the shared base: the critic's logits of each row's recorded action
   against the rewards the row has (r_g, r_b;
   :func:`pipeline.tasks.actor_critic.losses.critic_loss`), Adam with L2 on the base's kernels (the
   heads have their own, none by default), each epoch oversampled so that half its rows have a
   reward of 1, the pi-rotation of a window turning its action ``(dz, b, c)`` into ``(dz, -b, -c)``
   (the same grasp seen from the other side, :meth:`pipeline.geometry.Pose.jaw_flipped`), early
   stopping on the validation BCE;
2. the **actor** with the base and the critic fixed, on eq. 5.9 at the behaviour-cloning weight
   ``bc_weight`` (eq. 5.7; the chain anneals it over the rounds), on the base features of the
   same windows, early stopping on the validation loss.

The model folder holds the network (:class:`pipeline.networks.ActorCriticFCN`), the critic's
curves (``curves.csv``/``.png``), the actor's (``actor_curves.csv``) and the metrics of both.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pipeline.geometry import GRASP_WIDTHS_M, WINDOW_PX
from pipeline.networks import ACTOR_CRITIC_NETWORK, ActorCriticFCN
from pipeline.provenance import DataHasher
from pipeline.schema import camera_of, decode_color_png, decode_depth_png, read_tuples
from pipeline.tasks.actor_critic.labels import read_actor_critic_labels
from pipeline.tasks.actor_critic.losses import actor_loss, critic_loss, weighted_reward
from pipeline.training.common import (
    final_metrics,
    planar_manifest,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import (
    INPUT_CHANNELS,
    ActionWindows,
    augment,
    oversampled_order,
)
from pipeline.training.loop import (
    FitResult,
    fit_epochs,
    forward_precision,
    make_lr_scheduler,
    make_optimizer,
)
from pipeline.training.metrics import grasp_metrics
from pipeline.training.plots import write_curves_csv
from pipeline.windows import crop_windows, network_input

ACTOR_CURVES_CSV = "actor_curves.csv"
EVAL_BATCH = 512
IMAGE_COLUMNS = [
    "index",
    "pixel_size_m",
    "camera_height_m",
    "image_width",
    "image_height",
    "depth_before",
    "color_before",
]
CRITIC_QUALITY = (
    ("val_grasp_accuracy", "r_g accuracy"),
    ("val_grasp_precision_top5", "r_g precision, top 5 %"),
    ("val_cloning_accuracy", "r_b accuracy"),
)


@dataclass(frozen=True)
class TrainActorCriticConfig(TrainGraspConfig):
    """How the actor-critic of section 5.3 is trained: the planar training's fields for the
    critic (``epochs``, ``patience``... ; ``balance`` is always oversampling) and the actor's."""

    SECTION: ClassVar[str] = "train_actor_critic"

    actor_epochs: int = 20
    """Maximum epochs of the actor's training (early stopping on its validation loss)."""
    actor_learning_rate: float = 1e-3
    bc_weight: float = 1.0
    """w_b of eq. 5.7 the actor is trained at: 1 on demonstrations alone, down to 0."""
    num_hypotheses: int = 3
    """N_a, the actor's hypotheses per planar pose (5.3.1)."""
    head_weight_decay: float = 0.0
    """L2 on the kernels of both heads (``weight_decay`` is the base's). The critic's
    reward must be peaked in the action around the demonstrations: with the base's 0.01 the
    round-0 critic ranked a demonstration above its own pose noise in 66 % of pairs on
    validation, without it in 93-97 % (its head alone retrained on the same features)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.head_weight_decay < 0:
            raise ValueError(f"{self.SECTION} head_weight_decay must be >= 0")
        if self.actor_epochs < 1 or self.num_hypotheses < 1 or self.actor_learning_rate <= 0:
            raise ValueError(
                f"{self.SECTION} actor_epochs, num_hypotheses and actor_learning_rate must be "
                "positive"
            )
        if not 0.0 <= self.bc_weight <= 1.0:
            raise ValueError(f"{self.SECTION} bc_weight must be in [0, 1], got {self.bc_weight}")


@dataclass(frozen=True)
class CriticWindows(ActionWindows):
    """Labelled windows of the actor-critic in memory, one per label row: the planar
    :class:`ActionWindows` (``reward``: 1 where a reward the row has is 1, what the epochs
    balance) with the recorded action and both rewards."""

    action: torch.Tensor
    """(N, 3) float32 (dz m, b rad, c rad)."""
    grasp_reward: torch.Tensor
    """(N,) float32 r_g in {0, 1}, NaN: none."""
    cloning_reward: torch.Tensor
    """(N,) float32 r_b in {0, 1}, NaN: none."""


def load_critic_windows(
    tuples_path: Path, labels: pa.Table, channels: str, margin_px: int
) -> CriticWindows:
    """Crop the window of every label row from its tuple's image before (decoded once).

    Raises ``ValueError`` on no labels, indices missing from the tuples, mixed pixel sizes or
    colour missing where ``channels`` is ``"rgbd"``.
    """
    if labels.num_rows == 0:
        raise ValueError("no actor-critic labels: nothing to train on")
    index = labels.column("index")
    wanted = pc.unique(index)
    tuples = read_tuples(tuples_path, columns=IMAGE_COLUMNS)
    tuples = tuples.filter(pc.is_in(tuples.column("index"), value_set=wanted))
    if tuples.num_rows != len(wanted):
        raise ValueError(
            f"{len(wanted) - tuples.num_rows} labelled indices are not in {tuples_path} (or "
            "repeated there): the labels were made from other tuples"
        )
    pixel_sizes = np.unique(tuples.column("pixel_size_m").to_numpy())
    if len(pixel_sizes) != 1:
        raise ValueError(f"tuples mix pixel sizes {pixel_sizes.tolist()}: one model needs one")
    use_color = channels == "rgbd"
    if use_color and tuples.column("color_before").null_count:
        raise ValueError("tuples without a colour image: train with channels 'depth'")
    hasher = DataHasher()
    hasher.add_table(labels)
    position = {int(i): k for k, i in enumerate(tuples.column("index").to_pylist())}
    label_index = index.to_numpy()
    poses = np.stack([labels.column(c).to_numpy() for c in ("pose_x", "pose_y", "pose_a")], 1)
    size = WINDOW_PX + 2 * margin_px
    windows = torch.empty((labels.num_rows, len(INPUT_CHANNELS[channels]), size, size))
    rows_of = {}
    for row, i in enumerate(label_index):
        rows_of.setdefault(int(i), []).append(row)
    for i, rows in rows_of.items():
        tuple_row = tuples.slice(position[i], 1).to_pylist()[0]
        hasher.add_bytes(tuple_row["depth_before"])
        hasher.add_bytes(tuple_row["color_before"] if use_color else None)
        camera = camera_of(tuple_row)
        color = decode_color_png(tuple_row["color_before"]) if use_color else None
        image = torch.from_numpy(
            network_input(decode_depth_png(tuple_row["depth_before"]), color, camera)
        )
        images = image[None].expand(len(rows), -1, -1, -1)
        windows[rows] = crop_windows(images, camera, poses[rows], size)

    def column(name: str) -> torch.Tensor:
        values = labels.column(name).to_numpy(zero_copy_only=False)
        return torch.from_numpy(np.asarray(values, dtype=np.float32))

    grasp, cloning = column("grasp_reward"), column("cloning_reward")
    positive = torch.nan_to_num(torch.stack([grasp, cloning], 1), nan=0.0).amax(1) >= 0.5
    return CriticWindows(
        windows=windows,
        primitive_index=torch.from_numpy(
            labels.column("primitive_index").to_numpy().astype(np.int64)
        ),
        reward=positive.float(),
        action=torch.stack([column("dz_m"), column("b"), column("c")], 1),
        grasp_reward=grasp,
        cloning_reward=cloning,
        episode_index=labels.column("episode_index").to_numpy().astype(np.int64),
        margin_px=margin_px,
        pixel_size_m=float(pixel_sizes[0]),
        data_hash=hasher.hexdigest(),
    )


def _batches(data: CriticWindows, order: np.ndarray, config: TrainActorCriticConfig, rng):
    """(rows, windows, actions) of each training batch: augmented, the action's b and c turned
    with a window rotated by pi."""
    for start in range(0, len(order), config.batch_size):
        rows = torch.from_numpy(order[start : start + config.batch_size])
        if len(rows) < 2:  # batch norm needs two windows
            continue
        action = data.action[rows]
        if config.augment:
            x, flipped = augment(data.windows[rows], data.margin_px, rng, config.height_noise_m)
            action = torch.where(flipped[:, None], action * torch.tensor([1.0, -1.0, -1.0]), action)
        else:
            x = data.centre()[rows]
        yield rows, x.contiguous(), action


@torch.no_grad()
def critic_logits(model: ActorCriticFCN, data: CriticWindows) -> np.ndarray:
    """(N, 2P) logits of the recorded actions on the centred windows, model in eval mode."""
    model.eval()
    windows = data.centre()
    out = []
    for i in range(0, len(windows), EVAL_BATCH):
        features = model.features(windows[i : i + EVAL_BATCH])
        out.append(model.critic(features, data.action[i : i + EVAL_BATCH]).flatten(1))
    return torch.cat(out).numpy()


def critic_metrics(model: ActorCriticFCN, data: CriticWindows) -> dict[str, float]:
    """Validation BCE over every label, and the grasp metrics of r_g and of r_b apart."""
    logits = critic_logits(model, data)
    p = logits.shape[1] // 2
    rows = np.arange(len(data))
    primitive = data.primitive_index.numpy()
    metrics = {}
    total, count = 0.0, 0
    for name, reward, offset in (
        ("grasp", data.grasp_reward.numpy(), 0),
        ("cloning", data.cloning_reward.numpy(), p),
    ):
        known = ~np.isnan(reward)
        if not known.any():
            continue
        executed = logits[rows[known], offset + primitive[known]]
        part = grasp_metrics(executed, reward[known])
        total += part["bce"] * known.sum()
        count += int(known.sum())
        metrics |= {f"{name}_{k}": v for k, v in part.items()}
    metrics["bce"] = total / count
    return metrics


@torch.no_grad()
def actor_metrics(model: ActorCriticFCN, data: CriticWindows, bc_weight: float) -> dict[str, float]:
    """Eq. 5.9's loss of the centred windows and the mean best-hypothesis reward (eq. 5.7)."""
    model.eval()
    windows = data.centre()
    best = []
    for i in range(0, len(windows), EVAL_BATCH):
        _, logits = model.propose(model.features(windows[i : i + EVAL_BATCH]))
        reward = weighted_reward(logits.flatten(2), bc_weight, dim=2)  # (B, N_a, P)
        best.append(reward.max(dim=1).values.mean(dim=1))
    best_reward = torch.cat(best)
    return {"actor_loss": float(1.0 - best_reward.mean()), "best_reward": float(best_reward.mean())}


def critic_optimizer(
    model: ActorCriticFCN, config: TrainActorCriticConfig
) -> torch.optim.Optimizer:
    """Adam on the base (L2 ``weight_decay``) and the critic head (``head_weight_decay``)."""
    lr = config.learning_rate
    return make_optimizer(
        model,
        config,
        ((model.base, lr), (model.critic_head, lr)),
        (config.weight_decay, config.head_weight_decay),
    )


def fit_critic(
    model: ActorCriticFCN,
    train: CriticWindows,
    val: CriticWindows,
    config: TrainActorCriticConfig,
    rng: np.random.Generator,
) -> FitResult:
    """Step 1 of 5.3.2: the base and the critic head on the critic's BCE, at the step sizes of
    ``config.lr_schedule``."""
    optimizer = critic_optimizer(model, config)
    scheduler = make_lr_scheduler(optimizer, config)
    positive = train.reward.numpy()
    balanced = 0 < positive.sum() < len(positive)

    def run_epoch() -> tuple[dict[str, float], int]:
        model.train()
        order = oversampled_order(positive, rng) if balanced else rng.permutation(len(train))
        loss_sum, seen = 0.0, 0
        for rows, x, action in _batches(train, order, config, rng):
            with forward_precision(config):
                logits = model.critic(model.features(x), action).flatten(1).float()
            loss = critic_loss(
                logits,
                train.primitive_index[rows],
                train.grasp_reward[rows],
                train.cloning_reward[rows],
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += loss.item() * len(rows)
            seen += len(rows)
        if scheduler is not None:
            scheduler.step()
        return {"train_bce": loss_sum / max(seen, 1)}, seen

    return fit_epochs(
        model,
        run_epoch,
        lambda: critic_metrics(model, val),
        epochs=config.epochs,
        patience=config.patience,
        monitor="val_bce",
        name="train_critic",
    )


def fit_actor(
    model: ActorCriticFCN,
    train: CriticWindows,
    val: CriticWindows,
    config: TrainActorCriticConfig,
    rng: np.random.Generator,
) -> FitResult:
    """Step 2 of 5.3.2: the actor head on eq. 5.9, the base and the critic fixed."""
    model.requires_grad_(False)
    model.actor_head.requires_grad_(True)
    optimizer = make_optimizer(
        model.actor_head,
        config,
        ((model.actor_head, config.actor_learning_rate),),
        (config.head_weight_decay,),
    )

    def run_epoch() -> tuple[dict[str, float], int]:
        model.eval()  # the base's batch norm stays as the critic left it
        loss_sum, seen = 0.0, 0
        for _, x, _ in _batches(train, rng.permutation(len(train)), config, rng):
            with forward_precision(config):
                with torch.no_grad():
                    features = model.features(x)
                _, logits = model.propose(features)
            loss = actor_loss(logits.float(), config.bc_weight)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += loss.item() * len(x)
            seen += len(x)
        return {"train_actor_loss": loss_sum / max(seen, 1)}, seen

    try:
        return fit_epochs(
            model,
            run_epoch,
            lambda: actor_metrics(model, val, config.bc_weight),
            epochs=config.actor_epochs,
            patience=config.patience,
            monitor="val_actor_loss",
            name="train_actor",
        )
    finally:
        model.requires_grad_(True)


def _network_args(config: TrainActorCriticConfig) -> dict:
    return {
        "in_channels": len(INPUT_CHANNELS[config.channels]),
        "num_primitives": len(GRASP_WIDTHS_M),
        "num_hypotheses": config.num_hypotheses,
    }


def train_actor_critic(
    tuples_path: Path, labels_path: Path, out_dir: Path, config: TrainActorCriticConfig
) -> dict:
    """Train the critic, then the actor (5.3.2), and write the model folder ``out_dir``;
    returns its metrics. Raises ``ValueError`` on no labels, labels from other tuples, or a
    split that leaves either side empty."""
    out_dir = Path(out_dir)
    labels = read_actor_critic_labels(labels_path)
    data = load_critic_windows(tuples_path, labels, config.channels, config.margin_px)
    train, val, split = split_by_episode(data, config)
    rng = np.random.default_rng([config.seed, 53])
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        model = ActorCriticFCN(**_network_args(config))
        critic = fit_critic(model, train, val, config, rng)
        actor = fit_actor(model, train, val, config, rng)
    metrics = {
        **final_metrics(critic, split),
        "actor_best_epoch": actor.best_epoch,
        "actor_epochs_run": len(actor.history),
        **{k: v for k, v in actor.best.items() if k != "epoch"},
        "bc_weight": config.bc_weight,
        "actor_train_seconds": actor.train_seconds,
    }
    manifest = planar_manifest(
        ACTOR_CRITIC_NETWORK,
        _network_args(config),
        config,
        data.pixel_size_m,
        data.data_hash,
        metrics,
    )
    quality = tuple((k, label) for k, label in CRITIC_QUALITY if k in critic.history[0])
    return write_training_folder(
        out_dir,
        model,
        manifest,
        critic,
        {"quality": quality},
        extra=lambda folder: write_curves_csv(actor.history, folder / ACTOR_CURVES_CSV),
    )
