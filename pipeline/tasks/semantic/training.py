"""Training semantic grasping (thesis section 5.5): the object network, then the manipulation one.

Two steps, as in section 5.5.2 and Fig. 5.32:

1. **Object pre-training** (:mod:`pipeline.tasks.semantic.object_pretraining`).
   :class:`~pipeline.networks.ObjectNet` learns embeddings of the object images with the
   contrastive loss of eq. 5.13. An equality pair (y = 1) is two
   different augmentations (eq. 5.12's translation, rotation and mirroring,
   :func:`augment_object_images`) of one object image; an inequality pair (y = 0) is the
   augmentations of the object images of two different grasps. The thesis draws two distinct
   object *classes* for the latter; here the classes are unknown, so distinct grasps stand in
   for them (two grasps of objects of one class make a false negative, which the
   augmentation is there to soften, section 5.5.1). The thesis fine-tunes the last two layers
   of an ImageNet MobileNetV2; this network starts from scratch, so every layer is trained.
2. **Manipulation training.** :class:`~pipeline.networks.SemanticGraspFCN` starts with the
   grasp branch of the exported grasp model and a fresh object head; the pre-trained object
   network is kept fixed. Every optimiser step mixes grasp windows (masked BCE of eq. 5.2 on
   the grasp outputs r_g) and contrastive pairs (the window of a grasp and the augmented
   object image of the same grasp, y = 1, or of another one, y = 0: masked BCE on the object
   outputs r_o at the executed primitive, weighted by ``object_weight``). A grasp window
   without an object image gets no gradient through the object outputs ("omit any gradient
   update ... in case no object image was given"), so grasp data without semantic labels is
   reused. Early stopping watches the validation loss (grasp BCE + weighted object BCE) and
   keeps the best weights.

The output folder is the manipulation model folder of :mod:`pipeline.training.common`
(network ``"semantic_grasp"``: the P grasp primitives, then P ``"object"`` primitives of the
same widths) with the object network's own model folder in ``object/`` (network
``"object_embedding"``), both assembled beside the destination and renamed into place.

One module of about 560 lines, on purpose: the manipulation training's config, contrastive
pairs, mixed-batch fit and its two-folder output are one step of Fig. 5.32; the object
pre-training is apart (:mod:`pipeline.tasks.semantic.object_pretraining`).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pipeline.artifacts import ModelManifest, PrimitiveInfo
from pipeline.networks import GraspFCN, ObjectNet, SemanticGraspFCN
from pipeline.object_image import (
    OBJECT_FOLDER,
    OBJECT_IMAGE_PX,
    OBJECT_NETWORK,
    SEMANTIC_NETWORK,
)
from pipeline.provenance import DataHasher, code_revision
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.tasks.semantic.labels import read_contrastive_labels
from pipeline.tasks.semantic.object_pretraining import (
    OBJECT_CHANNELS,
    PRETRAIN_CURVES,
    ObjectImages,
    augment_object_images,
    embed,
    load_object_images,
    pretrain_object_net,
)
from pipeline.training.common import (
    final_metrics,
    load_grasp_model,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import TrainSemanticConfig
from pipeline.training.dataset import (
    ActionWindows,
    augment,
    load_action_windows,
    load_grasp_windows,
    oversampled_order,
    validation_mask,
)
from pipeline.training.loop import (
    EVAL_BATCH,
    FitResult,
    fit_epochs,
    forward_precision,
    make_lr_scheduler,
    make_optimizer,
    masked_bce,
)
from pipeline.training.metrics import grasp_metrics

SEMANTIC_CURVES = {
    "loss_name": "loss",
    "loss_title": "Loss (eq. 5.2: grasp + weighted object BCE)",
    "quality": (
        ("val_grasp_accuracy", "grasp accuracy"),
        ("val_object_accuracy", "object accuracy"),
        ("val_retrieval_accuracy", "retrieval accuracy"),
        ("val_retrieval_chance", "retrieval by chance"),
    ),
}


@dataclass(frozen=True)
class ContrastivePairs:
    """Contrastive pairs (eq. 5.12): a grasp window and an object image, and r'_o."""

    windows: ActionWindows
    """One window per distinct grasp (its ``reward`` is not used)."""
    window_row: np.ndarray
    """(N,) int64 row of ``windows`` of each pair."""
    object_row: np.ndarray
    """(N,) int64 row of the :class:`ObjectImages` of each pair."""
    index: np.ndarray
    """(N,) int64 tuple index of the grasp (pairs of one index share a window)."""
    primitive_index: torch.Tensor
    """(N,) int64 executed primitive of the grasp."""
    reward: torch.Tensor
    """(N,) float32 r'_o: 1 same grasp, 0 another one."""
    episode_index: np.ndarray
    """(N,) int64 episode of the grasp."""

    def __len__(self) -> int:
        return len(self.reward)

    def subset(self, mask: np.ndarray) -> ContrastivePairs:
        """The pairs where ``mask`` ((N,) bool) is true (the windows are shared)."""
        rows = np.flatnonzero(mask)
        return replace(
            self,
            window_row=self.window_row[rows],
            object_row=self.object_row[rows],
            index=self.index[rows],
            primitive_index=self.primitive_index[torch.from_numpy(rows)],
            reward=self.reward[torch.from_numpy(rows)],
            episode_index=self.episode_index[rows],
        )


def load_contrastive_pairs(
    tuples_path: Path,
    labels: pa.Table,
    objects: ObjectImages,
    channels: str,
    margin_px: int,
    num_primitives: int,
) -> ContrastivePairs:
    """Crop the window of every labelled grasp once and pair it with its object image.

    ``labels`` follow :data:`pipeline.tasks.semantic.labels.CONTRASTIVE_LABEL_SCHEMA`.
    Raises ``ValueError`` on no labels, labels of one class, a primitive outside
    [0, ``num_primitives``), an ``object_index`` without an object image, or grasp indices
    missing from the tuples.
    """
    if labels.num_rows == 0:
        raise ValueError("no contrastive labels: nothing to train the object outputs on")
    reward = labels.column("reward").to_numpy()
    if np.all(reward == reward[0]):
        raise ValueError(
            f"all {len(reward)} contrastive labels have reward {reward[0]:g}: training needs "
            "pairs of the same grasp and of different grasps"
        )
    primitive = labels.column("primitive_index").to_numpy().astype(np.int64)
    if primitive.min() < 0 or primitive.max() >= num_primitives:
        raise ValueError(f"contrastive primitive_index outside [0, {num_primitives})")
    object_row = pc.index_in(labels.column("object_index"), value_set=pa.array(objects.index))
    if object_row.null_count:
        missing = labels.column("object_index").filter(pc.is_null(object_row)).to_pylist()
        raise ValueError(
            f"{len(missing)} contrastive labels pair an object image the tuples do not have "
            f"(object_index e.g. {sorted(set(missing))[:5]}): those tuples have no object_color"
        )
    index = labels.column("index").to_numpy()
    _, first, window_row = np.unique(index, return_index=True, return_inverse=True)
    grasps = labels.select(["index", "episode_index", "primitive_index", "reward"]).take(first)
    return ContrastivePairs(
        windows=load_action_windows(tuples_path, grasps, channels, margin_px),
        window_row=window_row.astype(np.int64),
        object_row=object_row.to_numpy().astype(np.int64),
        index=index,
        primitive_index=torch.from_numpy(primitive),
        reward=torch.from_numpy(reward.astype(np.float32)),
        episode_index=labels.column("episode_index").to_numpy(),
    )


def _split_pairs(
    pairs: ContrastivePairs, objects: ObjectImages, config: TrainSemanticConfig
) -> tuple[ContrastivePairs, ContrastivePairs, dict[str, int]]:
    """Training and validation pairs by the grasp's episode. Training pairs with the object
    image of a validation episode are left out, so that no validation object image is seen."""
    is_val = validation_mask(pairs.episode_index, config.validation_fraction, config.seed)
    object_is_val = validation_mask(objects.episode_index, config.validation_fraction, config.seed)
    is_train = ~is_val & ~object_is_val[pairs.object_row]
    if not is_train.any() or not is_val.any():
        side = "validation" if not is_val.any() else "training"
        raise ValueError(
            f"the episode split leaves no {side} contrastive pairs "
            f"({len(np.unique(pairs.episode_index))} episodes, validation_fraction "
            f"{config.validation_fraction}): collect more episodes or change the fraction or "
            "the seed"
        )
    split = {
        "num_train_pairs": int(is_train.sum()),
        "num_val_pairs": int(is_val.sum()),
        "num_pairs_left_out": int((~is_train & ~is_val).sum()),
    }
    return pairs.subset(is_train), pairs.subset(is_val), split


def _label_order(reward: np.ndarray, balance: str, rng: np.random.Generator) -> np.ndarray:
    """One epoch's order: oversampled to a mean label of 0.5 where asked and possible."""
    if balance == "oversample" and 0 < np.sum(reward >= 0.5) < len(reward):
        return oversampled_order(reward, rng)
    return rng.permutation(len(reward))


def _grasp_batches(
    reward: np.ndarray, size: int, balance: str, rng: np.random.Generator
) -> Iterator[np.ndarray]:
    """Endless batches of grasp rows: epoch after epoch of :func:`_label_order`."""
    while True:
        order = _label_order(reward, balance, rng)
        for start in range(0, len(order), size):
            yield order[start : start + size]


def _windows(
    data: ActionWindows, rows: np.ndarray, config: TrainSemanticConfig, rng: np.random.Generator
) -> torch.Tensor:
    """(len(rows), C, 32, 32) training windows, augmented as the grasp training does."""
    rows = torch.from_numpy(rows)
    if config.augment:
        return augment(data.windows[rows], data.margin_px, rng, config.height_noise_m)[0]
    return data.centre()[rows]


def retrieval_accuracy(
    index: np.ndarray, reward: np.ndarray, logits: np.ndarray
) -> tuple[float, float]:
    """(N,) grasp index, r'_o and object logit of each pair -> (accuracy, chance).

    For every equality pair whose window also has inequality pairs: whether its own object
    image scores a higher r_o at that window than every other grasp's image. ``chance`` is
    what a random score would reach (the mean of 1 / (1 + negatives)). Both are 0 when no
    window has pairs of both kinds.
    """
    windows, inverse = np.unique(index, return_inverse=True)
    negative = reward < 0.5
    best_other = np.full(len(windows), -np.inf)
    np.maximum.at(best_other, inverse[negative], logits[negative])
    others = np.bincount(inverse[negative], minlength=len(windows))[inverse]  # (N,)
    ranked = ~negative & (others > 0)
    if not ranked.any():
        return 0.0, 0.0
    accuracy = np.mean(logits[ranked] > best_other[inverse[ranked]])
    return float(accuracy), float(np.mean(1.0 / (1.0 + others[ranked])))


def _executed(logits: torch.Tensor, primitive_index: torch.Tensor) -> torch.Tensor:
    """(B, P) logits, (B,) primitive -> (B,) logit of the executed primitive."""
    return logits.gather(1, primitive_index[:, None])[:, 0]


@torch.no_grad()
def validation_logits(
    model: SemanticGraspFCN,
    grasps: ActionWindows,
    pairs: ContrastivePairs,
    embeddings: torch.Tensor,
) -> tuple[np.ndarray, np.ndarray]:
    """(N_g,) executed grasp logits and (N_p,) executed object logits on centred windows.

    ``embeddings`` (M, E) are those of the un-augmented object images; the grasp windows get
    zero embeddings (their grasp logits do not depend on it). Model in eval mode.
    """
    model.eval()
    p = model.grasp.num_primitives
    windows = grasps.centre()
    grasp = [
        model(windows[i : i + EVAL_BATCH], embeddings.new_zeros(1, model.embedding_dim))
        for i in range(0, len(windows), EVAL_BATCH)
    ]
    grasp_logits = _executed(torch.cat(grasp).flatten(1)[:, :p], grasps.primitive_index)
    windows = pairs.windows.centre()
    obj = [
        model(
            windows[torch.from_numpy(pairs.window_row[i : i + EVAL_BATCH])],
            embeddings[torch.from_numpy(pairs.object_row[i : i + EVAL_BATCH])],
        )
        for i in range(0, len(pairs), EVAL_BATCH)
    ]
    object_logits = _executed(torch.cat(obj).flatten(1)[:, p:], pairs.primitive_index)
    return grasp_logits.numpy(), object_logits.numpy()


def _semantic_optimizer(model: SemanticGraspFCN, config: TrainSemanticConfig):
    """Adam as for grasping, with the object head at ``head_learning_rate`` where it is set."""
    if config.head_learning_rate is None:
        return make_optimizer(model, config)
    return make_optimizer(
        model,
        config,
        ((model.grasp, config.learning_rate), (model.object_head, config.head_learning_rate)),
    )


def fit_semantic(
    model: SemanticGraspFCN,
    object_net: ObjectNet,
    objects: ObjectImages,
    grasp_data: tuple[ActionWindows, ActionWindows],
    pair_data: tuple[ContrastivePairs, ContrastivePairs],
    config: TrainSemanticConfig,
) -> FitResult:
    """Train ``model`` in place on (train, val) grasp windows and contrastive pairs; the
    object network stays fixed. An epoch is one pass over the training pairs, each batch of
    ``batch_size`` pairs with ``batch_size`` grasp windows drawn from an endless stream."""
    (grasp_train, grasp_val), (pairs_train, pairs_val) = grasp_data, pair_data
    object_net.eval()  # fixed: batch norm statistics kept, no gradients, not optimised
    embeddings = embed(object_net, objects.images)  # (M, E), for validation
    rng = np.random.default_rng([config.seed, 5])
    generator = torch.Generator().manual_seed(config.seed + 2)
    grasp_batches = _grasp_batches(
        grasp_train.reward.numpy(), config.batch_size, config.balance, rng
    )
    optimizer = _semantic_optimizer(model, config)
    scheduler = make_lr_scheduler(optimizer, config)
    p = model.grasp.num_primitives

    def run_epoch() -> tuple[dict[str, float], int]:
        model.train()
        order = _label_order(pairs_train.reward.numpy(), config.balance, rng)
        sums = {"train_loss": 0.0, "train_grasp_bce": 0.0, "train_object_bce": 0.0}
        seen = 0
        for start in range(0, len(order), config.batch_size):
            pair_rows, grasp_rows = order[start : start + config.batch_size], next(grasp_batches)
            x = torch.cat(
                [
                    _windows(grasp_train, grasp_rows, config, rng),
                    _windows(pairs_train.windows, pairs_train.window_row[pair_rows], config, rng),
                ]
            )  # (B_g + B_p, C, 32, 32)
            images = objects.images[torch.from_numpy(pairs_train.object_row[pair_rows])]
            with forward_precision(config):
                with torch.no_grad():
                    z = object_net(augment_object_images(images, generator))  # (B_p, E)
                z = torch.cat([z.new_zeros(len(grasp_rows), z.shape[1]), z])
                logits = model(x, z).flatten(1).float()  # (B_g + B_p, 2P)
            grasp_rows, pair_rows = torch.from_numpy(grasp_rows), torch.from_numpy(pair_rows)
            grasp_bce = masked_bce(
                logits[: len(grasp_rows), :p],
                grasp_train.primitive_index[grasp_rows],
                grasp_train.reward[grasp_rows],
            )
            object_bce = masked_bce(
                logits[len(grasp_rows) :, p:],
                pairs_train.primitive_index[pair_rows],
                pairs_train.reward[pair_rows],
            )
            loss = grasp_bce + config.object_weight * object_bce
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            for key, value in zip(sums, (loss, grasp_bce, object_bce), strict=True):
                sums[key] += value.item() * len(pair_rows)
            seen += len(x)
        if scheduler is not None:
            scheduler.step()
        return {k: v / len(order) for k, v in sums.items()}, seen

    def validate() -> dict[str, float]:
        grasp_logits, object_logits = validation_logits(model, grasp_val, pairs_val, embeddings)
        grasp = grasp_metrics(grasp_logits, grasp_val.reward.numpy())
        obj = grasp_metrics(object_logits, pairs_val.reward.numpy())
        retrieval, chance = retrieval_accuracy(
            pairs_val.index, pairs_val.reward.numpy(), object_logits
        )
        return {
            "loss": grasp["bce"] + config.object_weight * obj["bce"],
            **{f"grasp_{k}": v for k, v in grasp.items()},
            **{f"object_{k}": v for k, v in obj.items()},
            "retrieval_accuracy": retrieval,
            "retrieval_chance": chance,
        }

    return fit_epochs(
        model,
        run_epoch,
        validate,
        epochs=config.epochs,
        patience=config.patience,
        monitor=f"val_{config.monitor}",
        name="train_semantic",
    )


def semantic_network(grasp: GraspFCN, embedding_dim: int) -> SemanticGraspFCN:
    """A :class:`SemanticGraspFCN` with ``grasp``'s weights and a fresh object head."""
    model = SemanticGraspFCN(grasp.in_channels, grasp.num_primitives, embedding_dim)
    model.grasp.load_state_dict(grasp.state_dict())
    return model


def object_primitives(grasp: tuple[PrimitiveInfo, ...]) -> tuple[PrimitiveInfo, ...]:
    """The object outputs r_o: one per grasp primitive, same width, kind ``"object"``."""
    return tuple(PrimitiveInfo(f"object_{p.name}", "object", p.gripper_width_m) for p in grasp)


def _object_manifest(
    grasp_manifest: ModelManifest,
    config: TrainSemanticConfig,
    objects: ObjectImages,
    metrics: dict,
) -> ModelManifest:
    """The grasp model's manifest made the object network's: one whole 64 x 64 RGB image in,
    one embedding out (no windows, strides or rotations: stride 1, one rotation of 0)."""
    return replace(
        grasp_manifest,
        network=OBJECT_NETWORK,
        network_args={"in_channels": len(OBJECT_CHANNELS), "embedding_dim": config.embedding_dim},
        input_channels=OBJECT_CHANNELS,
        pixel_size_m=objects.pixel_size_m,
        window_px=OBJECT_IMAGE_PX,
        stride=1,
        num_rotations=1,
        rotation_limit_rad=0.0,
        primitives=(),
        bin_size_m=config.bin_size_m,
        training_data_hash=objects.data_hash,
        code_revision=code_revision(),
        metrics=metrics,
        training=asdict(config),
        model_id="",
    )


def _semantic_manifest(
    grasp_manifest: ModelManifest,
    config: TrainSemanticConfig,
    pixel_size_m: float,
    data_hash: str,
    metrics: dict,
    object_model_id: str,
) -> ModelManifest:
    return replace(
        grasp_manifest,
        network=SEMANTIC_NETWORK,
        network_args={
            "in_channels": len(grasp_manifest.input_channels),
            "num_primitives": len(grasp_manifest.primitives),
            "embedding_dim": config.embedding_dim,
        },
        pixel_size_m=pixel_size_m,
        primitives=(*grasp_manifest.primitives, *object_primitives(grasp_manifest.primitives)),
        bin_size_m=config.bin_size_m,
        training_data_hash=data_hash,
        code_revision=code_revision(),
        metrics=metrics,
        training={
            **asdict(config),
            "grasp_model_id": grasp_manifest.model_id,
            "object_model_id": object_model_id,
            "grasp_training": grasp_manifest.training,
        },
        model_id="",
    )


def train_semantic(
    tuples_path: Path,
    grasp_labels_path: Path,
    contrastive_labels_path: Path,
    grasp_model_folder: Path,
    out_folder: Path,
    config: TrainSemanticConfig,
) -> dict:
    """Pre-train the object network, train the manipulation network, write ``out_folder``.

    ``out_folder`` becomes the manipulation model folder with the object model folder in
    ``out_folder / "object"``. Returns the manipulation training's metrics and the
    pre-training's (``pretrain_*``). Raises :class:`ArtifactError` if ``grasp_model_folder``
    is not a grasp model, ``ValueError`` on an input that differs from the grasp model's, no
    object images, contrastive labels pairing a tuple without one, labels of one class,
    indices missing from the tuples, or an episode split with an empty side.
    """
    out_folder = Path(out_folder)
    grasp, grasp_manifest = load_grasp_model(grasp_model_folder, config)
    objects = load_object_images(tuples_path)
    widths = tuple(p.gripper_width_m for p in grasp_manifest.primitives)
    grasp_data = load_grasp_windows(
        tuples_path,
        read_grasp_labels(grasp_labels_path),
        config.channels,
        config.margin_px,
        widths,
    )
    contrastive = read_contrastive_labels(contrastive_labels_path)
    pairs = load_contrastive_pairs(
        tuples_path,
        contrastive,
        objects,
        config.channels,
        config.margin_px,
        len(widths),
    )
    for data in (grasp_data, pairs.windows):
        if not np.isclose(data.pixel_size_m, grasp_manifest.pixel_size_m):
            raise ValueError(
                f"the tuples are at {data.pixel_size_m} m per pixel, the grasp model at "
                f"{grasp_manifest.pixel_size_m}"
            )
    grasp_train, grasp_val, grasp_split = split_by_episode(grasp_data, config)
    pairs_train, pairs_val, pair_split = _split_pairs(pairs, objects, config)
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        object_net, pretrain_result, object_split = pretrain_object_net(objects, config)
        model = semantic_network(grasp, config.embedding_dim)
        result = fit_semantic(
            model,
            object_net,
            objects,
            (grasp_train, grasp_val),
            (pairs_train, pairs_val),
            config,
        )
    split = {f"{k}_grasps" if k.startswith("num") else k: v for k, v in grasp_split.items()}
    metrics = final_metrics(result, {**split, **pair_split})
    hasher = DataHasher()
    hasher.add_table(contrastive.drop_columns(["sample"]))  # the numeric columns
    for part in (grasp_data.data_hash, pairs.windows.data_hash, objects.data_hash):
        hasher.add_bytes(part.encode())

    object_tmp = out_folder.with_name(f".{out_folder.name}.object")
    semantic_tmp = out_folder.with_name(f".{out_folder.name}.semantic")
    object_summary = write_training_folder(
        object_tmp,
        object_net,
        _object_manifest(
            grasp_manifest, config, objects, final_metrics(pretrain_result, object_split)
        ),
        pretrain_result,
        PRETRAIN_CURVES,
    )
    manifest = _semantic_manifest(
        grasp_manifest,
        config,
        grasp_data.pixel_size_m,
        hasher.hexdigest(),
        metrics,
        object_summary["model_id"],
    )
    summary = write_training_folder(semantic_tmp, model, manifest, result, SEMANTIC_CURVES)
    os.replace(object_tmp, semantic_tmp / OBJECT_FOLDER)
    if out_folder.exists():
        shutil.rmtree(out_folder)
    os.replace(semantic_tmp, out_folder)
    return {**summary, **{f"pretrain_{k}": v for k, v in object_summary.items()}}
