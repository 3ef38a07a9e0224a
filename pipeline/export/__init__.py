"""Export: a trained model folder -> the deployable folder with a verified ``model.onnx``.

The ONNX graph has dynamic batch, height and width, so one file serves the 32 x 32 training
window and every inference canvas (eq. 5.3). Before anything is written, ONNX Runtime is
checked against PyTorch on random inputs of two image sizes: the largest absolute difference
of the sigmoid outputs must stay within ``tolerance``; it is stored in the manifest's
metrics (``onnx_parity_max_abs_diff``).

A semantic grasping folder (network ``"semantic_grasp"``, section 5.5.2) exports into two: the
manipulation network, inputs ``"image"`` (B, C, H, W) and ``"embedding"`` (B, E) (or (1, E),
broadcast), output ``"logits"`` (B, 2P, H', W'); and in ``object/`` the object network, input
``"object_image"`` (B, 3, 64, 64), output ``"embedding"`` (B, E), whose parity is the largest
absolute difference of the embeddings. Both are verified before either is written, and the
pair is renamed into place together.

A pick-and-place folder (network ``"pick_and_place"``, thesis sections 6.5 and 6.7) exports
into three graphs beside the weights, for the inference of Fig. 6.7: ``grasp.onnx`` (the grasp
NN, ``"image"`` (B, C, H, W) -> ``"reward_embedding"`` (B, R_g + E, H', W'): the grasp logits,
then z_g), ``place.onnx`` (the place NN, the place-scene and goal images stacked, (B, 2C, H, W)
-> (B, 1 + E, H', W'): the r_p1 logit, then z_p) and ``merge.onnx`` (the merge NN,
``"difference"`` (N, E) = z_g - z_p -> ``"logits"`` (N,) of r_p). Their parity is the largest
absolute difference of the raw outputs (logits and embeddings), each recorded in the manifest.

Every folder written lists the SHA-256 of its ``weights.pt`` and ONNX files in its manifest
(``file_sha256``, :func:`pipeline.artifacts.save_artifact`); loading checks them, and the ONNX
graphs' input and output shapes (:func:`pipeline.inference.backends.check_graph`).
"""

from pipeline.export.folders import export_model, export_place, export_semantic
from pipeline.export.graphs import (
    CALIBRATION_SCENES,
    DIFFERENCE_NAME,
    EMBEDDING_NAME,
    OBJECT_INPUT_NAME,
    PARITY_TOLERANCE,
    PLACE_PARITY_TOLERANCE,
    REWARD_EMBEDDING_NAME,
    TEST_SCENES,
    ExportError,
    export_onnx,
    load_place_model,
    onnx_parity,
)

__all__ = [
    "CALIBRATION_SCENES",
    "DIFFERENCE_NAME",
    "EMBEDDING_NAME",
    "OBJECT_INPUT_NAME",
    "PARITY_TOLERANCE",
    "PLACE_PARITY_TOLERANCE",
    "REWARD_EMBEDDING_NAME",
    "TEST_SCENES",
    "ExportError",
    "export_model",
    "export_onnx",
    "export_place",
    "export_semantic",
    "load_place_model",
    "onnx_parity",
]
