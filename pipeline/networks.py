"""Networks, in a plain registry keyed by the name used in params (``NETWORKS``).

:class:`GraspFCN` is the planar grasping network of thesis section 5.1.2 (Fig. 5.1): trained
on 32 x 32 windows with one output per primitive, evaluated fully convolutionally on a whole
(rotated) image, where an input of side X gives outputs of side X' = (X - 32) / 2 + 1
(eq. 5.3). No pooling; a stride-2 first layer, then 3 x 3 convolutions that shrink the
feature map by 2 each while the kernels grow from 32 to 128; leaky ReLU and batch norm in
every hidden layer; dropout 0.3 before the output layer; a sigmoid output (applied by the
caller on the logits, so training can use the numerically stable BCE-with-logits).

Semantic grasping (section 5.5.2, Fig. 5.32) adds :class:`ObjectNet`, which maps an object
image to an embedding, and :class:`SemanticGraspFCN`, the grasp FCN with that embedding
concatenated at its third last layer.

Pick-and-place (chapter 6, Fig. 6.4) has :class:`PickPlaceNet`: a grasp and a place
:class:`RewardEmbeddingFCN` (reward and action embedding at every position) and the dense
:class:`MergeNet` on the difference of their embeddings.

6-DoF grasping (section 5.3.1, Fig. 5.15) has :class:`ActorCriticFCN`: the grasp FCN's base
with an actor head (non-planar actions per planar pose) and a critic head (grasp and
behaviour-cloning rewards of an action).
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from pipeline.geometry import WINDOW_PX

HIDDEN_CHANNELS = (32, 32, 32, 48, 48, 64, 64, 128)
"""Kernels of the 8 hidden layers: a 4 x 4 stride-2 layer (32 -> 15 px), then seven 3 x 3
layers (15 -> 1 px). Together with the 1 x 1 output layer: ~197k parameters (thesis: ~200k)."""
FIRST_KERNEL = 4
STRIDE = 2
DROPOUT = 0.3
LEAKY_SLOPE = 0.1


def output_size(input_px: int) -> int:
    """Output side X' for an input side X (eq. 5.3); raises below one window."""
    if input_px < WINDOW_PX:
        raise ValueError(f"input of {input_px} px is smaller than the {WINDOW_PX} px window")
    return (input_px - WINDOW_PX) // STRIDE + 1


def _block(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
    return [
        nn.Conv2d(c_in, c_out, kernel, stride=stride, bias=False),
        nn.BatchNorm2d(c_out),
        nn.LeakyReLU(LEAKY_SLOPE),
    ]


def base_layers(in_channels: int) -> nn.Sequential:
    """The hidden layers of Fig. 5.1 (:data:`HIDDEN_CHANNELS`): (B, C, H, W) -> (B, 128, H', W')."""
    layers: list[nn.Module] = _block(in_channels, HIDDEN_CHANNELS[0], FIRST_KERNEL, STRIDE)
    for c_in, c_out in itertools.pairwise(HIDDEN_CHANNELS):
        layers += _block(c_in, c_out, 3, 1)
    return nn.Sequential(*layers)


class GraspFCN(nn.Module):
    """Fig. 5.1: (B, C, H, W) image -> (B, P, H', W') grasp logits, one channel per primitive.

    For a 32 x 32 window the output is (B, P, 1, 1). ``in_channels`` is 4 for RGB-D
    (height, r, g, b), 1 for depth only.
    """

    def __init__(self, in_channels: int = 4, num_primitives: int = 4) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.num_primitives = num_primitives
        self.features = base_layers(in_channels)
        self.dropout = nn.Dropout(DROPOUT)
        self.head = nn.Conv2d(HIDDEN_CHANNELS[-1], num_primitives, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W) float32, H, W >= 32. Returns (B, P, H', W') logits."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        return self.head(self.dropout(self.features(image)))


class GraspShiftFCN(nn.Module):
    """Section 5.4.1: the grasp FCN and the shift FCN on one input, outputs concatenated.

    (B, C, H, W) -> (B, P_g + P_s, H', W') logits: the grasp primitives first (sigmoid: grasp
    probability psi), then the shift primitives (sigmoid: estimated shift reward rho of eq.
    5.10), so one inference yields every grasp and shift reward at every rotation and
    position. The two branches have the architecture of :class:`GraspFCN` and are trained
    apart (grasp: BCE, shift: MSE), as the thesis trains grasping and shifting separately.
    """

    def __init__(
        self, in_channels: int = 4, num_grasp_primitives: int = 4, num_shift_primitives: int = 4
    ) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.num_primitives = num_grasp_primitives + num_shift_primitives
        self.grasp = GraspFCN(in_channels, num_grasp_primitives)
        self.shift = GraspFCN(in_channels, num_shift_primitives)

    @property
    def branches(self) -> tuple[GraspFCN, GraspFCN]:
        return (self.grasp, self.shift)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W) float32, H, W >= 32. Returns (B, P_g + P_s, H', W') logits."""
        return torch.cat([self.grasp(image), self.shift(image)], dim=1)


OBJECT_STAGES = ((16, 1), (24, 2), (24, 1), (32, 2), (32, 1), (64, 2), (64, 1))
"""(output channels, stride) of the inverted residual blocks of :class:`ObjectNet`."""
OBJECT_EXPANSION = 4
OBJECT_FEATURES = 128
EMBEDDING_DIM = 32
OBJECT_HEAD_HIDDEN = 64


class _InvertedResidual(nn.Module):
    """MobileNetV2's block: 1x1 expand, 3x3 depthwise, 1x1 linear projection (+ skip)."""

    def __init__(self, c_in: int, c_out: int, stride: int, expansion: int) -> None:
        super().__init__()
        hidden = c_in * expansion
        self.skip = stride == 1 and c_in == c_out
        self.body = nn.Sequential(
            nn.Conv2d(c_in, hidden, 1, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU6(),
            nn.Conv2d(hidden, hidden, 3, stride, 1, groups=hidden, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU6(),
            nn.Conv2d(hidden, c_out, 1, bias=False),
            nn.BatchNorm2d(c_out),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x) if self.skip else self.body(x)


class ObjectNet(nn.Module):
    """The object NN of Fig. 5.32: (B, 3, 64, 64) RGB in [0, 1] -> (B, E) embedding.

    A small MobileNetV2-style network (inverted residual blocks, section 5.5.2), trained from
    scratch: the thesis fine-tunes an ImageNet MobileNetV2, but nothing can be downloaded
    here. A 3 x 3 stride-2 stem (64 -> 32 px), seven blocks down to 4 x 4, a 1 x 1 layer to
    128 features, global average pooling and a linear layer to the embedding.
    """

    def __init__(self, in_channels: int = 3, embedding_dim: int = EMBEDDING_DIM) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.embedding_dim = embedding_dim
        layers: list[nn.Module] = [
            nn.Conv2d(in_channels, OBJECT_STAGES[0][0], 3, 2, 1, bias=False),
            nn.BatchNorm2d(OBJECT_STAGES[0][0]),
            nn.ReLU6(),
        ]
        c_in = OBJECT_STAGES[0][0]
        for c_out, stride in OBJECT_STAGES:
            layers.append(_InvertedResidual(c_in, c_out, stride, OBJECT_EXPANSION))
            c_in = c_out
        layers += [
            nn.Conv2d(c_in, OBJECT_FEATURES, 1, bias=False),
            nn.BatchNorm2d(OBJECT_FEATURES),
            nn.ReLU6(),
            nn.AdaptiveAvgPool2d(1),
            nn.Flatten(),
        ]
        self.features = nn.Sequential(*layers)
        self.embed = nn.Linear(OBJECT_FEATURES, embedding_dim)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W) float32 (64 x 64 in this project). Returns (B, E)."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        return self.embed(self.features(image))


class SemanticGraspFCN(nn.Module):
    """Fig. 5.32: the manipulation NN of semantic grasping, conditioned on an object embedding.

    (B, C, H, W) image and (B, E) (or (1, E)) embedding -> (B, 2P, H', W') logits: P grasp
    logits (sigmoid: r_g, eq. 5.1) from :class:`GraspFCN` unchanged, then P object logits
    (sigmoid: r_o, eq. 5.12). The embedding is concatenated to the first layer with a width
    and height of 1 in training (the third last layer), expanded to the output size at
    inference, and followed by two 1 x 1 convolutions, so the object output at every position
    equals the windowed computation.
    """

    def __init__(
        self, in_channels: int = 4, num_primitives: int = 4, embedding_dim: int = EMBEDDING_DIM
    ) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.embedding_dim = embedding_dim
        self.num_primitives = 2 * num_primitives
        self.grasp = GraspFCN(in_channels, num_primitives)
        self.object_head = nn.Sequential(
            nn.Conv2d(HIDDEN_CHANNELS[-1] + embedding_dim, OBJECT_HEAD_HIDDEN, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(OBJECT_HEAD_HIDDEN, num_primitives, 1),
        )

    def forward(self, image: torch.Tensor, embedding: torch.Tensor) -> torch.Tensor:
        """image (B, C, H, W), embedding (B or 1, E) -> (B, 2P, H', W') logits."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        if embedding.ndim != 2 or embedding.shape[1] != self.embedding_dim:
            raise ValueError(
                f"expected (B, {self.embedding_dim}) embeddings, got {tuple(embedding.shape)}"
            )
        features = self.grasp.dropout(self.grasp.features(image))  # (B, 128, H', W')
        grasp = self.grasp.head(features)
        z = embedding[:, :, None, None].expand(features.shape[0], -1, *features.shape[2:])
        return torch.cat([grasp, self.object_head(torch.cat([features, z], dim=1))], dim=1)


PLACE_EMBEDDING_DIM = 48
"""Size of the action embeddings z_g and z_p of pick-and-place (the author's code: 48)."""
SHARED_LAYERS = 5
"""Hidden layers of :data:`HIDDEN_CHANNELS` that the reward and the embedding branch of a
pick-and-place FCN share (section 6.7.1: "share the first few layers")."""
MERGE_HIDDEN = (64, 32)


class RewardEmbeddingFCN(nn.Module):
    """The grasp NN and the place NN of pick-and-place (thesis section 6.5, Figs. 6.4, 6.5).

    (B, C, H, W) -> (B, R + E, H', W'): R reward logits (sigmoid: the grasp reward r_g per
    grasp primitive, or the pre-estimated place reward r_p1), then the E-dimensional action
    embedding (z_g or z_p), at every window position as in :class:`GraspFCN` (a 32 x 32
    window gives 1 x 1). The first :data:`SHARED_LAYERS` hidden layers are shared; the reward
    and the embedding branch each have the remaining layers of :data:`HIDDEN_CHANNELS`, then
    dropout and a 1 x 1 output layer as in :class:`GraspFCN`. The place NN takes the
    place-scene window and the result (training) or goal (inference) window stacked as
    channels, so ``in_channels`` is twice that of one image.
    """

    def __init__(
        self, in_channels: int, num_rewards: int, embedding_dim: int = PLACE_EMBEDDING_DIM
    ) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.num_rewards = num_rewards
        self.embedding_dim = embedding_dim
        shared: list[nn.Module] = _block(in_channels, HIDDEN_CHANNELS[0], FIRST_KERNEL, STRIDE)
        pairs = list(itertools.pairwise(HIDDEN_CHANNELS))
        for c_in, c_out in pairs[: SHARED_LAYERS - 1]:
            shared += _block(c_in, c_out, 3, 1)
        self.shared = nn.Sequential(*shared)

        def branch(c_out_last: int) -> nn.Sequential:
            layers: list[nn.Module] = []
            for c_in, c_out in pairs[SHARED_LAYERS - 1 :]:
                layers += _block(c_in, c_out, 3, 1)
            head = nn.Conv2d(HIDDEN_CHANNELS[-1], c_out_last, 1)
            return nn.Sequential(*layers, nn.Dropout(DROPOUT), head)

        self.reward = branch(num_rewards)
        self.embedding = branch(embedding_dim)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W) float32, H, W >= 32. Returns (B, R + E, H', W')."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        features = self.shared(image)
        return torch.cat([self.reward(features), self.embedding(features)], dim=1)


class MergeNet(nn.Module):
    """The merge NN of Fig. 6.4: the place reward r_p from z_g - z_p (section 6.5).

    A three-layer dense network, (..., E) embedding differences -> (...) logits (sigmoid:
    r_p, the probability that the place result is real, eq. 6.1).
    """

    def __init__(self, embedding_dim: int = PLACE_EMBEDDING_DIM) -> None:
        super().__init__()
        self.embedding_dim = embedding_dim
        sizes = (embedding_dim, *MERGE_HIDDEN)
        layers: list[nn.Module] = []
        for c_in, c_out in itertools.pairwise(sizes):
            layers += [nn.Linear(c_in, c_out), nn.LeakyReLU(LEAKY_SLOPE)]
        self.layers = nn.Sequential(*layers, nn.Linear(sizes[-1], 1))

    def forward(self, difference: torch.Tensor) -> torch.Tensor:
        """difference: (..., E) = z_g - z_p. Returns (...) logits."""
        if difference.shape[-1] != self.embedding_dim:
            raise ValueError(
                f"expected (..., {self.embedding_dim}) differences, got {tuple(difference.shape)}"
            )
        return self.layers(difference).squeeze(-1)


class PickPlaceNet(nn.Module):
    """The three networks of pick-and-place (Fig. 6.4) in one module, saved as one artifact.

    ``grasp``: :class:`RewardEmbeddingFCN` on grasp-scene images (R = the grasp primitives);
    ``place``: :class:`RewardEmbeddingFCN` on the place-scene image stacked with the result or
    goal image (R = 1); ``merge``: :class:`MergeNet`. ``forward`` is the training path on
    windows: grasp windows (B, C, 32, 32) and place pairs (B, 2C, 32, 32) -> (grasp logits
    (B, R_g), r_p1 logits (B,), r_p logits (B,)).
    """

    def __init__(
        self,
        image_channels: int = 1,
        num_grasp_primitives: int = 4,
        embedding_dim: int = PLACE_EMBEDDING_DIM,
    ) -> None:
        super().__init__()
        self.image_channels = image_channels
        self.num_grasp_primitives = num_grasp_primitives
        self.embedding_dim = embedding_dim
        self.grasp = RewardEmbeddingFCN(image_channels, num_grasp_primitives, embedding_dim)
        self.place = RewardEmbeddingFCN(2 * image_channels, 1, embedding_dim)
        self.merge = MergeNet(embedding_dim)

    def forward(
        self, grasp_windows: torch.Tensor, place_windows: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, C, 32, 32), (B, 2C, 32, 32) -> grasp logits (B, R_g), r_p1 (B,), r_p (B,)."""
        g = self.grasp(grasp_windows).flatten(1)  # (B, R_g + E)
        p = self.place(place_windows).flatten(1)  # (B, 1 + E)
        r = self.num_grasp_primitives
        merged = self.merge(g[:, r:] - p[:, 1:])
        return g[:, :r], p[:, 0], merged


ACTOR_CRITIC_NETWORK = "actor_critic"
ACTION_NAMES = ("dz", "b", "c")
ACTION_LIMITS = (0.03, 0.5, 0.5)
"""Bounds of the actor's actions: metres of height offset, radians of b and c (the lateral
angles of Fig. 5.14 stay within about 0.5 rad)."""
NUM_HYPOTHESES = 3
"""N_a, the actor's action hypotheses per planar pose (5.3.1: "in the order of three")."""
HEAD_CHANNELS = 64


def actor_critic_channels(num_hypotheses: int, num_primitives: int) -> int:
    """Channels of :class:`ActorCriticFCN`'s packed output: per hypothesis its action, then
    its 2P logits."""
    return num_hypotheses * (len(ACTION_NAMES) + 2 * num_primitives)


def unpack_actor_critic(
    packed: torch.Tensor, num_hypotheses: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """A packed output (B, N_a (3 + 2P), H', W') -> actions (B, N_a, 3, H', W') and logits
    (B, N_a, 2P, H', W') (views)."""
    b, _, h, w = packed.shape
    per = packed.view(b, num_hypotheses, -1, h, w)
    return per[:, :, : len(ACTION_NAMES)], per[:, :, len(ACTION_NAMES) :]


class ActorCriticFCN(nn.Module):
    """The fully convolutional actor-critic of 6-DoF grasping (thesis 5.3.1, Fig. 5.15).

    The base layers of :class:`GraspFCN` shared by two heads of 1 x 1 convolutions: the actor
    proposes ``num_hypotheses`` actions ``(dz, b, c)`` per planar pose (bounded by
    :data:`ACTION_LIMITS`, a scaled tanh), the critic maps the base features and one action,
    concatenated at its first layer, to two logits per primitive: r_g (eq. 5.5) in channels
    ``[0, P)``, r_b (eq. 5.6) in ``[P, 2P)``. :meth:`propose` gives actions (B, N_a, 3, H', W')
    and their logits (B, N_a, 2P, H', W'); ``forward`` packs both into one tensor of
    :func:`actor_critic_channels` channels (the graph a controller runs, split by
    :func:`unpack_actor_critic`);
    :meth:`critic` scores any action, e.g. a recorded one in training. Losses and noise are
    in :mod:`pipeline.tasks.actor_critic.losses`.
    """

    def __init__(
        self,
        in_channels: int = 4,
        num_primitives: int = 4,
        num_hypotheses: int = NUM_HYPOTHESES,
        head_channels: int = HEAD_CHANNELS,
    ) -> None:
        super().__init__()
        if num_hypotheses < 1:
            raise ValueError(f"num_hypotheses must be >= 1, got {num_hypotheses}")
        self.in_channels = in_channels
        self.num_primitives = num_primitives
        self.num_hypotheses = num_hypotheses
        self.base = base_layers(in_channels)
        features = HIDDEN_CHANNELS[-1]
        actions = len(ACTION_NAMES)
        self.actor_head = nn.Sequential(
            nn.Conv2d(features, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, num_hypotheses * actions, 1),
        )
        self.critic_head = nn.Sequential(
            nn.Conv2d(features + actions, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, 2 * num_primitives, 1),
        )
        self.register_buffer("limits", torch.tensor(ACTION_LIMITS).view(1, actions, 1, 1))

    def features(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W), H, W >= 32. Returns the base features (B, F, H', W')."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        return self.base(image)

    def actor(self, features: torch.Tensor) -> torch.Tensor:
        """(B, F, H', W') -> actions (B, N_a, 3, H', W') within :data:`ACTION_LIMITS`."""
        b, _, h, w = features.shape
        actions = len(ACTION_NAMES)
        # reshape, not view: the bf16 backend's channels-last features are not contiguous
        raw = self.actor_head(features).reshape(b * self.num_hypotheses, actions, h, w)
        return (torch.tanh(raw) * self.limits).reshape(b, self.num_hypotheses, actions, h, w)

    def critic(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Reward logits (B, 2P, H', W') of ``action`` (B, 3, H', W') or (B, 3), broadcast
        over the positions, given the base features (B, F, H', W')."""
        if action.ndim == 2:
            action = action[:, :, None, None].expand(-1, -1, *features.shape[2:])
        return self.critic_head(torch.cat([features, action / self.limits], dim=1))

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, N_a * (3 + 2P), H', W'): each hypothesis' action, then its
        logits (:meth:`unpack`)."""
        actions, logits = self.propose(self.features(image))
        packed = torch.cat([actions, logits], dim=2)
        # Channel counts from the module, not the tensor: a traced ONNX graph keeps them static.
        channels = self.num_hypotheses * (len(ACTION_NAMES) + 2 * self.num_primitives)
        return packed.reshape(packed.shape[0], channels, *packed.shape[3:])

    def unpack(self, packed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The output of ``forward`` -> actions and logits (:func:`unpack_actor_critic`)."""
        return unpack_actor_critic(packed, self.num_hypotheses)

    def propose(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's hypotheses on base features and the critic's logits of each: actions
        (B, N_a, 3, H', W'), logits (B, N_a, 2P, H', W'). The actor's training calls it on
        features computed without gradients (the base stays fixed)."""
        actions = self.actor(features)
        logits = torch.stack(
            [self.critic(features, actions[:, j]) for j in range(self.num_hypotheses)], dim=1
        )
        return actions, logits

    def actor_parameters(self) -> list[nn.Parameter]:
        """What the actor's training updates (the base stays fixed, 5.3.2)."""
        return list(self.actor_head.parameters())


def num_outputs(network_args: dict) -> int:
    """Output channels of a network from its constructor arguments (any class above; for
    :class:`PickPlaceNet` the grasp primitives)."""
    if "image_channels" in network_args:
        return int(network_args.get("num_grasp_primitives", 4))
    if "embedding_dim" in network_args and "num_primitives" in network_args:
        return 2 * int(network_args["num_primitives"])
    if "num_primitives" in network_args:
        return int(network_args["num_primitives"])
    return int(network_args.get("num_grasp_primitives", 4)) + int(
        network_args.get("num_shift_primitives", 4)
    )


NETWORKS: dict[str, type[nn.Module]] = {
    "grasp": GraspFCN,
    "grasp_shift": GraspShiftFCN,
    "object_embedding": ObjectNet,
    "semantic_grasp": SemanticGraspFCN,
    "pick_and_place": PickPlaceNet,
    ACTOR_CRITIC_NETWORK: ActorCriticFCN,
}
"""Network name (params, manifest ``network``) -> class."""


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
