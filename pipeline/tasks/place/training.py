"""Training pick-and-place (thesis sections 6.4, 6.5, 6.7.1): the grasp, place and merge NNs.

:func:`train_place` trains one :class:`~pipeline.networks.PickPlaceNet` on two streams, one
batch of each per optimiser step:

* **Hindsight samples** (the NCE samples of section 6.4, ``data/labels/hindsight.parquet``):
  the grasp window of the sample's grasp row, and the place window pair (place-scene image,
  result or goal image) cropped at the place pose composed with the sample's jiggle and
  stacked on channels. The place NN pre-estimates r_p1 from the pair alone; the merge NN
  gives r_p from z_g - z_p. Loss: BCE(r_p1) + 2 BCE(r_p) (eq. 6.1 with a uniform p(i), whose
  log p(i) is a constant taken up by the bias; section 6.7.1 doubles the final place reward's
  weight).
* **Grasp windows**: every labelled grasp row (success or not, the grasp labels of eq. 5.1),
  the masked BCE of eq. 5.2 on the executed primitive's r_g logit. The grasp reward is so
  learned from every grasp, the place reward only from successful ones (section 6.5).

Both batches go through the grasp NN in one call (one set of batch-norm statistics per step),
which computes what ``PickPlaceNet.forward`` does for the hindsight half. Adam, with an
optional coupled L2 on the kernels (``weight_decay``) and an optional weight of the positive
term of the place BCEs (``positive_weight``). Augmentation (``augment``): random mirrors of
the windows along their x and y axes, one draw per hindsight sample applied alike to its
grasp window and both place windows, and one per grasp-label window (the argument is at
:attr:`TrainPlaceConfig.augment`). Confident learning (section 6.4, 6.7.1): at the end of
epoch ``confident_learning_epoch`` the training "goal" samples that the network already
takes for real (sigma(r_p) > ``confident_threshold``) are removed from the training set,
once.

Every image is decoded once and every window cropped once, up front
(:mod:`pipeline.tasks.place.samples`). The split is by
episode (hindsight samples by their place row's, grasps by their own). Validation per epoch:
the grasp metrics, r_p1 and r_p accuracy and BCE, r_p accuracy and BCE per kind, and the
rank metrics that matter to the controller's argmax (:data:`RANK_PAIRS`): the fraction of
(hindsight, noise) pairs of one place or one grasp where the hindsight r_p logit is the
higher. ``val_place_bce`` = BCE(r_p1) + 2 BCE(r_p) is over the validation samples other than
"goal" ones (confident learning is there because those labels stop being right as the
network improves, so they are reported apart). The kept epoch is the one with the best
``monitor`` (:data:`MONITORS`). The output folder is that of
:mod:`pipeline.training.common`.

One module of about 590 lines, on purpose: its config (100 lines of documented fields), the
two-stream fit with confident learning and the validation metrics it monitors are one
training; the samples are apart (:mod:`pipeline.tasks.place.samples`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.artifacts import ModelManifest
from pipeline.config import load_config
from pipeline.geometry import (
    DEFAULT_BIN_INNER_M,
    GRASP_WIDTHS_M,
    BinGeometry,
)
from pipeline.networks import PLACE_EMBEDDING_DIM, PickPlaceNet
from pipeline.provenance import DataHasher
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.tasks.place.controller import PickPlaceController
from pipeline.tasks.place.labels import AUGMENTED_HINDSIGHT, GOAL, HINDSIGHT, OTHER_HINDSIGHT
from pipeline.tasks.place.place_error import logged_places, offline_place_error
from pipeline.tasks.place.samples import (
    PlaceSamples,
    load_place_samples,
    read_hindsight_labels,
    step_windows,
)
from pipeline.training.common import (
    final_metrics,
    planar_manifest,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import CHANNEL_MODES
from pipeline.training.dataset import (
    INPUT_CHANNELS,
    ActionWindows,
    load_grasp_windows,
    validation_mask,
)
from pipeline.training.loop import EVAL_BATCH, FitResult, fit_epochs, masked_bce
from pipeline.training.metrics import grasp_metrics

NETWORK = "pick_and_place"
PLACE_WEIGHT = 2.0
"""Weight of BCE(r_p) against BCE(r_p1) and the grasp BCE (section 6.7.1: "double")."""
GOAL_KIND = GOAL
"""The hindsight kind that confident learning removes and the monitored loss leaves out."""
RANK_PAIRS = {
    "augmented": (AUGMENTED_HINDSIGHT, "place_index"),
    "other": (OTHER_HINDSIGHT, "grasp_index"),
    "goal": (GOAL, "place_index"),
}
"""Rank metric ``val_rp_rank_<name>`` -> (the noise kind a hindsight sample is compared with,
the index both share): the jiggled copies of its own pair (the place pose), the other places
with its own grasp (which grasp goes where), its own goal pair."""
POOLED_RANKS = ("augmented", "other")
"""The rank metrics whose pairs ``val_rp_rank`` pools."""
PLACE_ERROR_MONITORS = {
    "val_place_error_mm_median": False,
    "val_place_error_mm_mean": False,
    "val_place_error_within_10mm": True,
}
"""The offline place error's metrics (:mod:`pipeline.tasks.place.place_error`) that may be
monitored, -> whether higher is better."""
MONITORS = {
    "val_rp_rank": True,
    "val_rp_rank_augmented": True,
    "val_rp_rank_other": True,
    "val_place_bce": False,
    **PLACE_ERROR_MONITORS,
}
"""Metrics that may pick the kept epoch -> whether higher is better. ``val_rp_rank`` pools
the pairs of ``val_rp_rank_augmented`` and ``val_rp_rank_other`` (wins / pairs over both,
so the more numerous pairs weigh more and the metric is less noisy than either): the
controller takes the argmax of r_g r_p over grasp-place pairs, so what it needs is that the
executed (real) outcome scores above a slightly shifted place and above a place meant for
another grasp; a shift or a stretch of all logits, which the BCE punishes and ranking
ignores, does not change its choice. The goal comparison is left out: goal and result
images should converge (section 6.4). The offline place error scores the controller's argmax
itself, over every place pose (:data:`PLACE_ERROR_MONITORS`)."""

PLACE_CURVES = {
    "loss_name": "place_bce",
    "loss_title": "Place loss (eq. 6.1: BCE(r_p1) + 2 BCE(r_p))",
    "quality": (
        ("val_rp_rank", "r_p rank (aug., other)"),
        ("val_rp_accuracy", "r_p accuracy"),
        ("val_rp1_accuracy", "r_p1 accuracy"),
        ("val_grasp_accuracy", "grasp accuracy"),
    ),
}


@dataclass(frozen=True)
class TrainPlaceConfig:
    """Params section ``train_place``: how pick-and-place is trained (section 6.7.1)."""

    SECTION: ClassVar[str] = "train_place"

    epochs: int = 30
    """Epochs; one epoch is one pass over the training hindsight samples."""
    batch_size: int = 64
    """Hindsight samples per optimiser step, and as many grasp windows."""
    learning_rate: float = 2e-4
    """Adam step size (section 6.7.1)."""
    channels: str = "depth"
    """Input of each image: ``"depth"`` (height only; the thesis' general model) or
    ``"rgbd"`` (height, r, g, b; its screw model)."""
    confident_learning_epoch: int | None = 10
    """After this epoch the confident "goal" samples leave the training set (the thesis: after
    100 of its epochs); ``None``: never."""
    confident_threshold: float = 0.7
    """A training goal sample with sigma(r_p) above this is removed (section 6.7.1: 0.7)."""
    validation_fraction: float = 0.2
    """Fraction of episodes held out, chosen by a hash of the episode index."""
    seed: int = 0
    """Seeds the split, the initial weights, dropout, the batch order and the mirrors."""
    num_threads: int = 2
    """PyTorch CPU threads during training; 0 keeps PyTorch's default."""
    bin_size_m: tuple[float, float, float] = DEFAULT_BIN_INNER_M
    """Inner size of the bins the model is meant for (manifest; the controller's canvas)."""
    patience: int | None = None
    """Stop after this many epochs without a better ``monitor``; ``None``: run all."""
    augment: bool = True
    """Mirror each training sample with probability 1/2 along the window x axis and, apart,
    along its y axis: the grasp window and both place windows of a sample alike, and each
    grasp-label window on its own (:func:`mirror_windows`). The parallel gripper is symmetric
    under both mirrors of its frame, and the mirror image of a world of achiral objects is a
    world as real: mirroring it maps an executed pick-and-place to one with the same outcome,
    whose windows are the old ones mirrored by the same reflection in the gripper frame. Both
    mirrors at once are the rotation by pi, valid for chiral objects too; a single mirror is
    not (turn ``augment`` off for, e.g., screws, whose threads are chiral)."""
    weight_decay: float = 0.0
    """L2 penalty on the convolution and dense kernels, (weight_decay / 2) |w|^2 added to the
    loss: Adam's coupled weight decay, as ``train_grasp``'s ``weight_decay`` (batch-norm
    parameters and biases are not penalised). Off by default: 0.01 changed nothing measurable
    in a pilot of 385 places once ``augment`` was on."""
    positive_weight: float | None = 1.0
    """Weight of the positive (C = 1) term in BCE(r_p1) and BCE(r_p) (``pos_weight`` of
    BCE-with-logits); ``None``: negatives / positives of the epoch's training samples. 1.0
    is eq. 6.1 unweighted, the default: a weight w multiplies the odds sigma(r_p) estimates
    by about w, which raises the accuracy on positives but not the ranking the controller
    uses (:data:`MONITORS`), and moves what ``confident_threshold`` means (in the pilot, 44
    goal samples removed instead of 6)."""
    monitor: str = "val_rp_rank"
    """The validation metric that picks the kept epoch (and ``patience``), one of
    :data:`MONITORS`."""
    place_error_places: int = 100
    """Validation hindsight places on which the offline place error
    (:mod:`pipeline.tasks.place.place_error`) is measured after every epoch, as
    ``val_place_error_*``; 0: not measured (then it cannot be the ``monitor``)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "learning_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"{self.SECTION} {name} must be positive, got {getattr(self, name)}"
                )
        if self.batch_size < 2:
            raise ValueError(f"{self.SECTION} batch_size must be at least 2 (batch norm)")
        for name in ("confident_learning_epoch", "patience"):
            value = getattr(self, name)
            if value is not None and not value >= 1:
                raise ValueError(f"{self.SECTION} {name} must be >= 1 or null, got {value}")
        if not 0.0 <= self.confident_threshold <= 1.0:
            raise ValueError(
                f"{self.SECTION} confident_threshold must be in [0, 1], "
                f"got {self.confident_threshold}"
            )
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(
                f"{self.SECTION} validation_fraction must be in (0, 1), "
                f"got {self.validation_fraction}"
            )
        if self.channels not in CHANNEL_MODES:
            raise ValueError(
                f"{self.SECTION} channels must be one of {CHANNEL_MODES}: {self.channels!r}"
            )
        if self.num_threads < 0:
            raise ValueError(f"{self.SECTION} num_threads must be >= 0, got {self.num_threads}")
        if len(self.bin_size_m) != 3 or min(self.bin_size_m) <= 0:
            raise ValueError(
                f"{self.SECTION} bin_size_m must be 3 positive sizes: {self.bin_size_m}"
            )
        if not isinstance(self.augment, bool):
            raise ValueError(f"{self.SECTION} augment must be true or false, got {self.augment!r}")
        if not self.weight_decay >= 0:
            raise ValueError(f"{self.SECTION} weight_decay must be >= 0, got {self.weight_decay}")
        if self.positive_weight is not None and not self.positive_weight > 0:
            raise ValueError(
                f"{self.SECTION} positive_weight must be positive or null, "
                f"got {self.positive_weight}"
            )
        if self.monitor not in MONITORS:
            raise ValueError(
                f"{self.SECTION} monitor must be one of {sorted(MONITORS)}: {self.monitor!r}"
            )
        if isinstance(self.place_error_places, bool) or not (
            isinstance(self.place_error_places, int) and self.place_error_places >= 0
        ):
            raise ValueError(
                f"{self.SECTION} place_error_places must be an integer >= 0, "
                f"got {self.place_error_places!r}"
            )
        if self.monitor in PLACE_ERROR_MONITORS and not self.place_error_places:
            raise ValueError(
                f"{self.SECTION} monitor {self.monitor!r} needs place_error_places >= 1"
            )

    @classmethod
    def from_dict(cls, d: dict) -> TrainPlaceConfig:
        """The config of a params section (:func:`pipeline.config.load_config`)."""
        return load_config(cls, d, cls.SECTION)


def _split_samples(
    samples: PlaceSamples, config: TrainPlaceConfig
) -> tuple[PlaceSamples, PlaceSamples, dict[str, int]]:
    """Training and validation samples by episode; ``ValueError`` when either side is empty
    or validation has nothing but goal samples.

    A sample is on the side of its place row's episode (``episode_index``) when every row it
    shows (:attr:`PlaceSamples.row_episodes`) is on that side too, and is dropped otherwise
    (``num_cross_split_samples``): an other-hindsight sample pairs a grasp with the real
    pair of a place that may be of any episode. Kept across the split, a validation place's
    real pair would be trained as a negative (the noise of a training grasp) and validation
    other-hindsight samples would show pairs trained as positives.
    """
    fraction, seed = config.validation_fraction, config.seed
    is_val = validation_mask(samples.episode_index, fraction, seed)
    rows_val = validation_mask(samples.row_episodes.ravel(), fraction, seed)
    rows_val = rows_val.reshape(samples.row_episodes.shape)
    crossing = np.where(is_val, ~rows_val.all(axis=1), rows_val.any(axis=1))
    if is_val.all() or not (is_val & ~crossing & (samples.kind != GOAL_KIND)).any():
        side = "training" if is_val.all() else "validation"
        raise ValueError(
            f"the episode split leaves no {side} hindsight samples "
            f"({len(np.unique(samples.episode_index))} episodes, validation_fraction "
            f"{config.validation_fraction}): collect more episodes or change the fraction or seed"
        )
    train, val = samples.subset(~is_val & ~crossing), samples.subset(is_val & ~crossing)
    split = {
        "num_train_samples": len(train),
        "num_val_samples": len(val),
        "num_cross_split_samples": int(crossing.sum()),
        "train_sample_episodes": len(np.unique(train.episode_index)),
        "val_sample_episodes": len(np.unique(val.episode_index)),
    }
    for kind in sorted(set(samples.kind.tolist())):
        split[f"num_samples_{kind}"] = int(np.sum(samples.kind == kind))
    return train, val, split


def _check_monitor(pair_counts: dict[str, int], config: TrainPlaceConfig) -> None:
    """Raises ``ValueError`` when ``config.monitor`` is a rank metric without pairs among
    the validation samples (``pair_counts`` of :func:`rank_pair_counts`): it would be NaN."""
    if not config.monitor.startswith("val_rp_rank"):
        return
    names = (
        POOLED_RANKS
        if config.monitor == "val_rp_rank"
        else (config.monitor.removeprefix("val_rp_rank_"),)
    )
    if not sum(pair_counts[f"num_rank_pairs_{n}"] for n in names):
        kinds = " or ".join(RANK_PAIRS[n][0] for n in names)
        raise ValueError(
            f"{config.SECTION} monitor {config.monitor!r}: the validation samples have no "
            f"hindsight sample paired with {kinds} ones; monitor 'val_place_bce' instead"
        )


def _batches(size: int, batch_size: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Endless batches of row indices: one shuffled pass after another."""
    while True:
        order = rng.permutation(size)
        for start in range(0, size, batch_size):
            yield order[start : start + batch_size]


def _bce(logits: np.ndarray, label: np.ndarray) -> float:
    return float(np.mean(np.logaddexp(0.0, logits) - label * logits))


def _accuracy(logits: np.ndarray, label: np.ndarray) -> float:
    return float(np.mean((logits > 0) == (label >= 0.5)))


def rank_pairs(
    logits: np.ndarray, kind: np.ndarray, key: np.ndarray, negative_kind: str
) -> tuple[float, int]:
    """(wins, pairs): of the (hindsight sample, ``negative_kind`` sample) pairs with equal
    ``key``, how many there are and in how many the hindsight logit is the higher, a tie
    counting 1/2. All arguments (N,)."""
    positive, negative = kind == HINDSIGHT, kind == negative_kind
    order = np.argsort(key[negative], kind="stable")
    neg_key, neg_logit = key[negative][order], logits[negative][order]
    pos_key, pos_logit = key[positive], logits[positive]
    low = np.searchsorted(neg_key, pos_key, "left")
    counts = np.searchsorted(neg_key, pos_key, "right") - low
    total = int(counts.sum())
    starts = np.cumsum(counts) - counts
    rows = np.repeat(low - starts, counts) + np.arange(total)
    pos, neg = np.repeat(pos_logit, counts), neg_logit[rows]
    return float(np.sum((pos > neg) + 0.5 * (pos == neg))), total


def rank_fraction(
    logits: np.ndarray, kind: np.ndarray, key: np.ndarray, negative_kind: str
) -> float:
    """The fraction wins / pairs of :func:`rank_pairs` (the AUC of those pairs); NaN without
    pairs."""
    wins, pairs = rank_pairs(logits, kind, key, negative_kind)
    return wins / pairs if pairs else float("nan")


@torch.no_grad()
def place_logits(model: PickPlaceNet, samples: PlaceSamples) -> tuple[np.ndarray, np.ndarray]:
    """(N,) r_p1 and (N,) r_p logits of the samples, model in eval mode."""
    model.eval()
    rp1, rp = [], []
    for start in range(0, len(samples), EVAL_BATCH):
        rows = np.arange(start, min(start + EVAL_BATCH, len(samples)))
        _, r1, r = model(samples.grasp_windows(rows), samples.place_windows(rows))
        rp1.append(r1)
        rp.append(r)
    return torch.cat(rp1).numpy(), torch.cat(rp).numpy()


@torch.no_grad()
def grasp_logits(model: PickPlaceNet, data: ActionWindows) -> np.ndarray:
    """(N,) logits of the executed grasp primitive on the (centred) windows, eval mode."""
    model.eval()
    windows = data.centre()
    r = model.num_grasp_primitives
    out = [
        model.grasp(windows[i : i + EVAL_BATCH]).flatten(1)[:, :r]
        for i in range(0, len(windows), EVAL_BATCH)
    ]
    return torch.cat(out).gather(1, data.primitive_index[:, None])[:, 0].numpy()


PlaceError = Callable[[PickPlaceNet], dict[str, float]]
"""A model -> its offline place error metrics (``place_error_*``) on fixed logged places."""


def validation_metrics(
    model: PickPlaceNet,
    grasps: ActionWindows,
    samples: PlaceSamples,
    place_error: PlaceError | None = None,
) -> dict[str, float]:
    """The grasp metrics (``grasp_*``), ``rp1_*``/``rp_*`` BCE and accuracy and ``place_bce``
    over the non-goal samples (unweighted, whatever ``positive_weight``),
    ``rp_accuracy_<kind>``/``rp_bce_<kind>``, the rank metrics ``rp_rank_<name>`` of
    :data:`RANK_PAIRS` and ``rp_rank`` on the pairs of :data:`POOLED_RANKS` (:data:`MONITORS`),
    and with ``place_error`` its metrics."""
    metrics = {
        f"grasp_{k}": v
        for k, v in grasp_metrics(grasp_logits(model, grasps), grasps.reward.numpy()).items()
    }
    rp1, rp = place_logits(model, samples)
    label = samples.label.numpy()
    scored = samples.kind != GOAL_KIND
    metrics |= {
        "rp1_bce": _bce(rp1[scored], label[scored]),
        "rp1_accuracy": _accuracy(rp1[scored], label[scored]),
        "rp_bce": _bce(rp[scored], label[scored]),
        "rp_accuracy": _accuracy(rp[scored], label[scored]),
    }
    metrics["place_bce"] = metrics["rp1_bce"] + PLACE_WEIGHT * metrics["rp_bce"]
    for kind in sorted(set(samples.kind.tolist())):
        mask = samples.kind == kind
        metrics[f"rp_accuracy_{kind}"] = _accuracy(rp[mask], label[mask])
        metrics[f"rp_bce_{kind}"] = _bce(rp[mask], label[mask])
    counts = {}
    for name, (kind, key) in RANK_PAIRS.items():
        counts[name] = rank_pairs(rp, samples.kind, getattr(samples, key), kind)
        wins, pairs = counts[name]
        metrics[f"rp_rank_{name}"] = wins / pairs if pairs else float("nan")
    wins, pairs = (sum(counts[n][k] for n in POOLED_RANKS) for k in (0, 1))
    metrics["rp_rank"] = wins / pairs if pairs else float("nan")
    if place_error is not None:
        metrics |= place_error(model)
    return metrics


def place_error_of(
    tuples_path: Path, samples: PlaceSamples, config: TrainPlaceConfig
) -> PlaceError | None:
    """The offline place error on ``config.place_error_places`` hindsight places of
    ``samples`` (the validation side), read once; None where that count is 0."""
    if not config.place_error_places:
        return None
    color = config.channels == "rgbd"
    places = logged_places(tuples_path, samples, config.place_error_places, color, config.seed)
    manifest = place_manifest(config, samples.pixel_size_m, "validation", {})
    geometry = BinGeometry(*config.bin_size_m)

    def measure(model: PickPlaceNet) -> dict[str, float]:
        controller = PickPlaceController.from_model(model, manifest)
        return offline_place_error(controller, places, geometry)

    return measure


def rank_pair_counts(samples: PlaceSamples) -> dict[str, int]:
    """``num_rank_pairs_<name>``: the pairs of each metric of :data:`RANK_PAIRS`."""
    zeros = np.zeros(len(samples))
    return {
        f"num_rank_pairs_{name}": rank_pairs(zeros, samples.kind, getattr(samples, key), kind)[1]
        for name, (kind, key) in RANK_PAIRS.items()
    }


def confident_goals(model: PickPlaceNet, samples: PlaceSamples, threshold: float) -> np.ndarray:
    """(N,) bool: the goal samples with sigma(r_p) > ``threshold`` (section 6.4)."""
    goal = samples.kind == GOAL_KIND
    confident = np.zeros(len(samples), bool)
    if goal.any():
        _, rp = place_logits(model, samples.subset(goal))
        confident[np.flatnonzero(goal)] = 1.0 / (1.0 + np.exp(-rp.astype(np.float64))) > threshold
    return confident


def _adam(model: PickPlaceNet, config: TrainPlaceConfig) -> torch.optim.Adam:
    """Adam with the coupled L2 ``weight_decay`` on the kernels (parameters of >= 2 dims)."""
    kernels = [p for p in model.parameters() if p.ndim > 1]
    others = [p for p in model.parameters() if p.ndim <= 1]
    groups = [
        {"params": kernels, "weight_decay": config.weight_decay},
        {"params": others, "weight_decay": 0.0},
    ]
    return torch.optim.Adam(groups, lr=config.learning_rate)


def _positive_weight(samples: PlaceSamples, config: TrainPlaceConfig) -> torch.Tensor | None:
    """The ``pos_weight`` of the place BCEs: ``config.positive_weight``, or for ``None``
    negatives / positives of ``samples``; ``None`` (no weighting) where that is 1."""
    weight = config.positive_weight
    if weight is None:
        positives = float(samples.label.sum())
        weight = (len(samples) - positives) / positives if positives else 1.0
    return None if weight == 1.0 else torch.tensor(float(weight))


@dataclass
class PlaceFit:
    """The training result and what confident learning removed."""

    result: FitResult
    confident_removed: int
    """Training goal samples removed after ``confident_learning_epoch`` (0 if never run)."""


def fit_place(
    model: PickPlaceNet,
    grasp_data: tuple[ActionWindows, ActionWindows],
    sample_data: tuple[PlaceSamples, PlaceSamples],
    config: TrainPlaceConfig,
    place_error: PlaceError | None = None,
) -> PlaceFit:
    """Train ``model`` in place on (train, val) grasp windows and hindsight samples; keeps the
    epoch with the best ``config.monitor`` (early stopping with ``config.patience``);
    ``place_error`` (:func:`place_error_of`) joins every epoch's validation."""
    (grasps, grasps_val), (samples, samples_val) = grasp_data, sample_data
    rng = np.random.default_rng([config.seed, 6])
    mirror_rng = np.random.default_rng([config.seed, 7])  # own stream: same batch order either way
    grasp_batches = _batches(len(grasps), config.batch_size, rng)
    optimizer = _adam(model, config)
    r = model.num_grasp_primitives
    removed = 0

    def run_epoch() -> tuple[dict[str, float], int]:
        model.train()
        pos_weight = _positive_weight(samples, config)
        order = rng.permutation(len(samples))
        sums = dict.fromkeys(("loss", "grasp_bce", "place_bce", "rp1_bce", "rp_bce"), 0.0)
        count, seen = 0, 0
        for start in range(0, len(order), config.batch_size):
            rows = order[start : start + config.batch_size]
            if len(rows) < 2:  # batch norm of the place NN needs two windows
                continue
            g_rows = torch.from_numpy(next(grasp_batches))
            grasp_windows, sample_windows, place_windows = step_windows(
                grasps, g_rows, samples, rows, mirror_rng if config.augment else None
            )
            g = model.grasp(torch.cat([grasp_windows, sample_windows])).flatten(1)
            p = model.place(place_windows).flatten(1)  # (B, 1 + E); g: (B_g + B, R_g + E)
            label = samples.label[torch.from_numpy(rows)]
            grasp_bce = masked_bce(
                g[: len(g_rows), :r], grasps.primitive_index[g_rows], grasps.reward[g_rows]
            )
            rp = model.merge(g[len(g_rows) :, r:] - p[:, 1:])
            weighted = [
                F.binary_cross_entropy_with_logits(z, label, pos_weight=pos_weight)
                for z in (p[:, 0], rp)
            ]
            loss = grasp_bce + weighted[0] + PLACE_WEIGHT * weighted[1]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():  # the unweighted BCE, as validation reports it
                rp1_bce, rp_bce = (
                    F.binary_cross_entropy_with_logits(z, label) for z in (p[:, 0], rp)
                )
            values = (loss, grasp_bce, rp1_bce + PLACE_WEIGHT * rp_bce, rp1_bce, rp_bce)
            for key, value in zip(sums, values, strict=True):
                sums[key] += value.item() * len(rows)
            count += len(rows)
            seen += len(rows) + len(g_rows)
        record = {f"train_{k}": v / max(count, 1) for k, v in sums.items()}
        record["train_goal_samples"] = int(np.sum(samples.kind == GOAL_KIND))
        record["train_positive_weight"] = 1.0 if pos_weight is None else float(pos_weight)
        return record, seen

    def confident_learning(epoch: int) -> None:
        nonlocal samples, removed
        if epoch == config.confident_learning_epoch:
            confident = confident_goals(model, samples, config.confident_threshold)
            removed = int(confident.sum())
            samples = samples.subset(~confident)

    result = fit_epochs(
        model,
        run_epoch,
        lambda: validation_metrics(model, grasps_val, samples_val, place_error),
        epochs=config.epochs,
        patience=config.patience,
        monitor=config.monitor,
        name="train_place",
        higher_is_better=MONITORS[config.monitor],
        after_epoch=confident_learning,
        shown=("val_place_bce", "val_rp_rank", "val_place_error_mm_median"),
    )
    return PlaceFit(result, removed)


def network_args(config: TrainPlaceConfig) -> dict:
    """Constructor arguments of the :class:`PickPlaceNet` of ``config``."""
    return {
        "image_channels": len(INPUT_CHANNELS[config.channels]),
        "num_grasp_primitives": len(GRASP_WIDTHS_M),
        "embedding_dim": PLACE_EMBEDDING_DIM,
    }


def place_manifest(
    config: TrainPlaceConfig, pixel_size_m: float, data_hash: str, metrics: dict
) -> ModelManifest:
    """The manifest of a pick-and-place model: ``input_channels`` are those of one image (the
    place NN takes two images, 2C channels); ``primitives`` the grasp NN's reward outputs."""
    return planar_manifest(NETWORK, network_args(config), config, pixel_size_m, data_hash, metrics)


def train_place(
    tuples_path: Path,
    grasp_labels_path: Path,
    hindsight_labels_path: Path,
    out_dir: Path,
    config: TrainPlaceConfig,
) -> dict:
    """Train the pick-and-place networks and write the model folder ``out_dir``; returns its
    metrics (the kept epoch's, the split sizes, ``confident_removed``).

    Raises ``ValueError`` on bad or one-class labels, indices missing from the tuples, tuples
    of the wrong kind, null images, mixed pixel sizes, or an episode split with an empty side.
    """
    labels = read_hindsight_labels(hindsight_labels_path)
    grasp_data = load_grasp_windows(
        tuples_path, read_grasp_labels(grasp_labels_path), config.channels, 0, GRASP_WIDTHS_M
    )
    samples = load_place_samples(tuples_path, labels, config.channels)
    if not np.isclose(grasp_data.pixel_size_m, samples.pixel_size_m):
        raise ValueError(
            f"grasp rows at {grasp_data.pixel_size_m} m per pixel, place rows at "
            f"{samples.pixel_size_m}: one model needs one"
        )
    grasp_train, grasp_val, grasp_split = split_by_episode(grasp_data, config)
    train, val, sample_split = _split_samples(samples, config)
    pair_counts = rank_pair_counts(val)
    _check_monitor(pair_counts, config)
    place_error = place_error_of(tuples_path, val, config)
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        model = PickPlaceNet(**network_args(config))
        fit = fit_place(model, (grasp_train, grasp_val), (train, val), config, place_error)
    split = {
        "num_train_grasps": grasp_split["num_train"],
        "num_val_grasps": grasp_split["num_val"],
        "grasp_train_episodes": grasp_split["train_episodes"],
        "grasp_val_episodes": grasp_split["val_episodes"],
    }
    metrics = final_metrics(
        fit.result,
        {**split, **sample_split, **pair_counts, "confident_removed": fit.confident_removed},
    )
    hasher = DataHasher()
    for part in (grasp_data.data_hash, samples.data_hash):
        hasher.add_bytes(part.encode())
    manifest = place_manifest(config, samples.pixel_size_m, hasher.hexdigest(), metrics)
    return write_training_folder(Path(out_dir), model, manifest, fit.result, PLACE_CURVES)
