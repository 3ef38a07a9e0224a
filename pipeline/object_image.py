"""The object image of semantic grasping (thesis section 5.5.1, Fig. 5.32): format, input.

After a successful grasp the cell sets the object down on the table (a third scene,
``OBJECT_SCENE``) and a fixed top-down orthographic camera takes a colour and a depth image
of it: :data:`OBJECT_IMAGE_PX` square at :data:`OBJECT_PIXEL_SIZE_M` (a 10 cm field of view,
larger than every training object). The object network sees the colour image only, as in the
thesis (a regular RGB image, not necessarily orthographic); the depth is logged too.
"""

from __future__ import annotations

import numpy as np

OBJECT_SCENE = "object"
"""Scene name of the object camera: topics ``/camera/object/{depth,color,calibration}``."""
OBJECT_IMAGE_PX = 64
"""Side of the object image in pixels."""
OBJECT_PIXEL_SIZE_M = 0.1 / OBJECT_IMAGE_PX
"""Pixel size of the object image: a 10 cm field of view."""
SEMANTIC_NETWORK = "semantic_grasp"
"""Manifest ``network`` of the manipulation NN of semantic grasping (Fig. 5.32)."""
OBJECT_NETWORK = "object_embedding"
"""Manifest ``network`` of the object NN (Fig. 5.32)."""
OBJECT_FOLDER = "object"
"""Subfolder of a semantic model folder that holds the object NN's model folder."""


def object_network_input(color: np.ndarray) -> np.ndarray:
    """(64, 64, 3) uint8 RGB object image -> (3, 64, 64) float32 in [0, 1], the network input."""
    expected = (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3)
    if color.shape != expected or color.dtype != np.uint8:
        raise ValueError(
            f"an object image must be {expected} uint8 RGB, got {color.shape} {color.dtype}"
        )
    return np.moveaxis(color.astype(np.float32) / 255.0, 2, 0)
