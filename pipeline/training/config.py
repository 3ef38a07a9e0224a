"""The configs of the training stages (params sections ``train_grasp``, ``train_shift``,
``train_semantic``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from pipeline.config import load_config
from pipeline.cpu import native_bf16
from pipeline.geometry import DEFAULT_BIN_INNER_M
from pipeline.networks import EMBEDDING_DIM

BALANCE_MODES = ("oversample", "none", "changed")
CHANGED_REWARD = 0.02
"""A shift whose reward is further than this from 0.5 changed the grasp probability."""
CHANNEL_MODES = ("rgbd", "depth")
LR_SCHEDULES = ("constant", "cosine")
PRECISIONS = ("fp32", "bf16", "auto")


@dataclass(frozen=True)
class TrainGraspConfig:
    """How the planar grasp network of section 5.1.2 is trained (section 5.1.3)."""

    SECTION: ClassVar[str] = "train_grasp"

    epochs: int = 50
    """Maximum number of epochs; early stopping usually ends training before."""
    batch_size: int = 64
    """Windows per optimiser step."""
    learning_rate: float = 1e-3
    """Adam step size."""
    weight_decay: float = 0.01
    """L2 penalty on the convolution kernels, (weight_decay / 2) * |w|^2 added to the loss,
    i.e. Adam's coupled weight decay (section 5.1.2: "l2 regularization with a low 0.01
    weight"). Batch-norm parameters and biases are not penalised."""
    validation_fraction: float = 0.2
    """Fraction of episodes held out for validation, chosen by a hash of the episode index."""
    seed: int = 0
    """Seeds the split, the weights' initialisation, dropout, batch order and augmentation."""
    patience: int = 10
    """Stop after this many epochs without a lower validation BCE; the best weights are kept."""
    balance: str = "oversample"
    """``"oversample"``: repeat the rarer outcome so the mean reward seen in training is 0.5
    (section 5.1.3: "an average reward of around 0.5 ... is preferred"); ``"none"``;
    ``"changed"`` (regression): repeat the rarer of the labels that changed the grasp
    probability (further than ``CHANGED_REWARD`` from 0.5) and those that did not, so that
    each is half of every epoch."""
    augment: bool = True
    """Random translation jitter and rotation by pi of the training windows (a parallel gripper
    is symmetric under pi, so the window rotated by 180 degrees shows the same grasp)."""
    jitter_px: int = 1
    """Largest translation of a training window along each axis, in pixels (with ``augment``)."""
    height_noise_m: float = 0.0
    """Standard deviation of Gaussian noise added to every height pixel (with ``augment``)."""
    channels: str = "rgbd"
    """Network input: ``"rgbd"`` (height, r, g, b) or ``"depth"`` (height only)."""
    num_threads: int = 0
    """PyTorch CPU threads during training; 0 keeps PyTorch's default."""
    bin_size_m: tuple[float, float, float] = DEFAULT_BIN_INNER_M
    """Inner length, width and depth of the bin the model is meant for (written to the
    manifest; the controller sizes its inference canvas from it)."""
    lr_schedule: str = "constant"
    """``"constant"``: Adam at ``learning_rate`` throughout; ``"cosine"``: every step size
    annealed to 0 over ``epochs`` (``torch.optim.lr_scheduler.CosineAnnealingLR``, stepped
    per epoch), so the later epochs settle instead of jumping in validation BCE and early
    stopping does not keep a lucky first epoch."""
    precision: str = "fp32"
    """Arithmetic of the training steps' forward passes (grasp, shift, the semantic
    manipulation network, the actor-critic; not the object network's pretraining):
    ``"fp32"``; ``"bf16"``, under ``torch.autocast("cpu", torch.bfloat16)`` (the weights,
    the optimiser, the loss and validation stay fp32; 1.1-1.4x the windows per second of the
    grasp network on 2 Zen 4 cores with native bf16, ``benchmarks/train_throughput.py``,
    emulated and slow elsewhere);
    ``"auto"``: bf16 where the CPU computes it natively (:func:`pipeline.cpu.native_bf16`),
    else fp32."""

    def __post_init__(self) -> None:
        positive = ("epochs", "batch_size", "learning_rate", "patience")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"{self.SECTION} {name} must be positive, got {getattr(self, name)}"
                )
        if self.batch_size < 2:
            raise ValueError(f"{self.SECTION} batch_size must be at least 2 (batch norm)")
        if self.weight_decay < 0 or self.height_noise_m < 0 or self.jitter_px < 0:
            raise ValueError(f"{self.SECTION} weight_decay, height_noise_m, jitter_px must be >= 0")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(
                f"{self.SECTION} validation_fraction must be in (0, 1), "
                f"got {self.validation_fraction}"
            )
        if self.balance not in BALANCE_MODES:
            raise ValueError(
                f"{self.SECTION} balance must be one of {BALANCE_MODES}: {self.balance}"
            )
        if self.channels not in CHANNEL_MODES:
            raise ValueError(
                f"{self.SECTION} channels must be one of {CHANNEL_MODES}: {self.channels}"
            )
        if self.num_threads < 0:
            raise ValueError(f"{self.SECTION} num_threads must be >= 0, got {self.num_threads}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"{self.SECTION} lr_schedule must be one of {LR_SCHEDULES}: {self.lr_schedule}"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(
                f"{self.SECTION} precision must be one of {PRECISIONS}: {self.precision}"
            )
        if len(self.bin_size_m) != 3 or min(self.bin_size_m) <= 0:
            raise ValueError(
                f"{self.SECTION} bin_size_m must be 3 positive sizes: {self.bin_size_m}"
            )

    @property
    def uses_bf16(self) -> bool:
        """Whether the training steps run their forward passes in bf16 on this machine."""
        return self.precision == "bf16" or (self.precision == "auto" and native_bf16())

    @property
    def margin_px(self) -> int:
        """Extra pixels cropped on each side of a window, room for the translation jitter."""
        return self.jitter_px if self.augment else 0

    @classmethod
    def from_dict(cls, d: dict) -> TrainGraspConfig:
        """The config of a params section (:func:`pipeline.config.load_config`)."""
        return load_config(cls, d, cls.SECTION)


@dataclass(frozen=True)
class TrainShiftConfig(TrainGraspConfig):
    """How the shift network of section 5.4.1 is trained: the same fields, a regression (MSE)
    on the rewards of eq. 5.10. Most shifts change nothing (r_s = 0.5), so by default the
    shifts that changed the grasp probability are repeated to half of every epoch."""

    SECTION: ClassVar[str] = "train_shift"
    balance: str = "changed"
    weight_decay: float = 0.0
    """L2 on the kernels. The grasp training's 0.01 adds a penalty far above the MSE of the
    shift rewards (about 2e-3): with it the network stayed at the constant prediction."""
    init_from_grasp: bool = True
    """Start the shift network's convolution layers from the exported grasp network's (the
    features that tell a graspable configuration apart); its 1 x 1 output layer starts anew.
    On 1933 shifts: validation MSE 0.00230 against 0.00240 from scratch (constant 0.00235)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.balance == "oversample":
            raise ValueError(
                "train_shift balance must be 'changed' or 'none': shift rewards are regressed"
            )


SEMANTIC_MONITORS = ("loss", "object_bce")


@dataclass(frozen=True)
class TrainSemanticConfig(TrainGraspConfig):
    """How semantic grasping (section 5.5.2) is trained: the object network is pre-trained on
    the contrastive loss of eq. 5.13, then the manipulation network (the exported grasp
    network plus the object head) on the grasp rewards and the object rewards of eq. 5.12.

    The inherited fields apply to the manipulation training (``batch_size`` grasp windows and
    ``batch_size`` contrastive pairs per step; ``balance="oversample"`` brings both to a mean
    label of 0.5; ``augment`` jitters and turns both kinds of window by pi); ``seed``,
    ``validation_fraction``, ``patience``, ``num_threads`` and ``batch_size`` (object images
    per step) apply to the pre-training too."""

    SECTION: ClassVar[str] = "train_semantic"

    learning_rate: float = 1e-3
    """Adam step size of the manipulation training (measured on 2000 semantic attempts: at
    2e-4 the object outputs learned nothing in 13 epochs)."""
    weight_decay: float = 0.0
    """L2 on the kernels. The grasp training's 0.01 keeps the object head from learning at
    all: with 352 object images the object BCE stayed at its prior (0.565 against 0.562 for
    always 0.25), against 0.49-0.51 at 0 or 0.001."""
    pretrain_epochs: int = 30
    """Maximum number of epochs of the object network's contrastive pre-training."""
    object_weight: float = 1.0
    """Weight of the object reward's BCE against the grasp reward's BCE in the loss."""
    head_learning_rate: float | None = None
    """Adam step size of the fresh object head; ``None``: ``learning_rate``. The grasp branch
    starts trained, the head from scratch, and the head only learns from the product of
    window and object image (every window and every image is half positive), so it may need
    larger steps than the branch it sits on."""
    monitor: str = "loss"
    """Validation figure early stopping watches: ``"loss"`` (grasp BCE + weighted object BCE)
    or ``"object_bce"`` (the object BCE alone, which the grasp BCE's epoch-to-epoch jumps
    otherwise hide)."""
    pretrain_learning_rate: float = 1e-3
    """Adam step size of the pre-training (the object network starts from scratch)."""
    margin: float = 1.0
    """The distance m of eq. 5.13 beyond which different objects add no loss; validation
    counts a pair as right when its embedding distance is on its side of m / 2."""
    embedding_dim: int = EMBEDDING_DIM
    """Length E of the object embedding."""

    def __post_init__(self) -> None:
        super().__post_init__()
        positive = (
            "object_weight",
            "pretrain_epochs",
            "pretrain_learning_rate",
            "margin",
            "embedding_dim",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"{self.SECTION} {name} must be positive, got {getattr(self, name)}"
                )
        if self.balance == "changed":
            raise ValueError(
                "train_semantic balance must be 'oversample' or 'none': both rewards are binary"
            )
        if self.head_learning_rate is not None and not self.head_learning_rate > 0:
            raise ValueError(
                f"{self.SECTION} head_learning_rate must be positive, got {self.head_learning_rate}"
            )
        if self.monitor not in SEMANTIC_MONITORS:
            raise ValueError(
                f"{self.SECTION} monitor must be one of {SEMANTIC_MONITORS}, got {self.monitor!r}"
            )
