"""A model's reward heatmap of a tuple's image before (thesis Fig. 5.2), for the viewer.

A grasp or combined grasp/shift model folder runs in a
:class:`~pipeline.controller.GraspController` on the row's depth (and colour) image before,
with the bin of its manifest; the heatmap is the mean reward over rotations and the
primitives of the row's kind (grasp or shift). Semantic grasping and pick-and-place models need
a target or a goal that a tuple alone does not give, and are refused at start. The controller
runs one image at a time (a lock); the most recent heatmaps are kept.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from pipeline.artifacts import ArtifactError, load_manifest
from pipeline.controller import GraspController
from pipeline.geometry import BinGeometry
from pipeline.object_image import SEMANTIC_NETWORK
from pipeline.schema import camera_of, decode_color_png, decode_depth_png
from pipeline.tasks.place.controller import PLACE_NETWORK

CACHED_HEATMAPS = 64


class ModelHeatmaps:
    """Heatmaps of one grasp (or grasp/shift) model folder."""

    def __init__(self, folder: Path, backend: str = "auto") -> None:
        network = load_manifest(folder).network
        if network in (SEMANTIC_NETWORK, PLACE_NETWORK):
            raise ArtifactError(
                f"{folder} is a {network} model: its heatmap needs a target or a goal that a "
                "tuple does not give; give a grasp or grasp/shift model"
            )
        self.controller = GraspController.from_folder(folder, backend=backend)
        self.bin = BinGeometry(*self.controller.manifest.bin_size_m)
        self._lock = threading.Lock()
        self._cache: OrderedDict[tuple[int, str], np.ndarray] = OrderedDict()

    @property
    def model_id(self) -> str:
        return self.controller.manifest.model_id

    @property
    def pixel_size_m(self) -> float:
        return self.controller.manifest.pixel_size_m

    def kind_of(self, primitive: str) -> str:
        """The heatmap's primitive kind for a row of ``primitive``: its own if the model has it."""
        kind = "shift" if primitive.startswith("shift") else "grasp"
        return kind if self.controller.primitive_indices(kind).size else "grasp"

    def of_row(self, row: dict) -> np.ndarray:
        """(n, n) heatmap of ``row`` (with ``depth_before`` and ``color_before``)."""
        kind = self.kind_of(str(row["primitive"]))
        key = (int(row["index"]), kind)
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
            depth = decode_depth_png(row["depth_before"])
            color = row.get("color_before")
            color = decode_color_png(color) if color is not None else None
            if self.controller.needs_color and color is None:
                raise ArtifactError("the model needs colour and the row has none")
            inference = self.controller.infer(depth, color, camera_of(row), self.bin)
            heat = self.controller.heatmap(inference, kind)
            self._cache[key] = heat
            while len(self._cache) > CACHED_HEATMAPS:
                self._cache.popitem(last=False)
            return heat
