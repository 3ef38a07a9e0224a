"""The JSON schemas of the cell's own records (actions, results, episodes, gripper state,
ground truth, projections) and the validator the writer and convert apply to them."""

from __future__ import annotations

from typing import Any

from pipeline.messages.format import (
    ACTION_TOPIC,
    EPISODE_TOPIC,
    GRIPPER_TOPIC,
    GROUND_TRUTH_TOPIC,
    ORTHOGRAPHIC,
    RESULT_TOPIC,
)


def _numbers(names: str, description: str) -> dict:
    """Properties ``names`` (space separated), each a JSON number described by ``description``."""
    return {name: {"type": "number", "description": description} for name in names.split()}


def _object(description: str, properties: dict) -> dict:
    """A JSON-schema object whose properties are all required."""
    return {
        "type": "object",
        "description": description,
        "required": list(properties),
        "properties": properties,
    }


def _titled(title: str, description: str, properties: dict) -> dict:
    """A top-level channel schema: a titled object with every property required."""
    return {"title": title, **_object(description, properties)}


_POSE = _object(
    "Pose (x, y, z) metres, (a, b, c) radians: extrinsic a about z, then intrinsic b, c "
    "(thesis section 3.3.2).",
    _numbers("x y z", "metres") | _numbers("a b c", "radians"),
)
_INT = {"type": "integer"}
_NUMBER = {"type": "number"}
_STRING = {"type": "string"}
_BOOLEAN = {"type": "boolean"}
_OPTIONAL_INT = {"type": ["integer", "null"]}
_OPTIONAL_STRING = {"type": ["string", "null"]}
_STRINGS = {"type": "array", "items": _STRING}


def _described(schema: dict, description: str) -> dict:
    """``schema`` with a description."""
    return {**schema, "description": description}


def _with_optional(schema: dict, properties: dict) -> dict:
    """An object ``schema`` with more ``properties`` that may be absent (minor additions)."""
    return {**schema, "properties": {**schema["properties"], **properties}}


ACTION_SCHEMA = _with_optional(
    _titled(
        "cell.Action",
        "An action the cell is about to execute, chosen on the before-images.",
        {
            "action_id": _described(_INT, "Unique in the file."),
            "episode_index": _INT,
            "scene": _described(_STRING, "The bin (scene) the action acts in, e.g. bin_a."),
            "primitive": _described(_STRING, "grasp_0..grasp_3, shift_x, shift_y, place, ..."),
            "primitive_index": _INT,
            "pose": _described(_POSE, "The primitive's pose in the scene's bin frame."),
            "pixel": _object(
                "Image pixel (column u, row v) of the pose in the before-image.",
                _numbers("u v", "pixels"),
            ),
            "rotation_index": _INT,
            "gripper_width_m": _described(_NUMBER, "Pre-shaped gripper width, metres."),
            "policy": _described(_STRING, "How the action was chosen, e.g. random, top5, max."),
            "estimated_reward": _described({"type": ["number", "null"]}, "Null without a model."),
            "model_id": _described(_OPTIONAL_STRING, "Id of the model used, null without one."),
            "image_time_ns": _described(_INT, "Log time of the before-images of the scene."),
        },
    ),
    {
        "grasp_action_id": _described(
            _OPTIONAL_INT,
            "Optional (since 1.2), pick-and-place: the grasp whose object a place sets down; "
            "absent or null otherwise.",
        ),
        "goal_image_time_ns": _described(
            _OPTIONAL_INT,
            "Optional (since 1.2), pick-and-place: log time of the goal images of the place, "
            "on the action scene's own camera topics; absent or null without a goal.",
        ),
    },
)
RESULT_SCHEMA = _with_optional(
    _titled(
        "cell.Result",
        "The outcome of the action with the same action_id.",
        {
            "action_id": _INT,
            "reward": _NUMBER,
            "grasp_success": _BOOLEAN,
            "collision": _described(_BOOLEAN, "A force stop during the approach."),
            "final_gripper_width_m": _described(_NUMBER, "Jaw opening after closing, metres."),
            "durations_s": {
                "type": "object",
                "description": "Seconds of cell time per phase of the action.",
                "additionalProperties": _NUMBER,
            },
            "duration_s": _described(_NUMBER, "Total seconds of cell time of the action."),
            "image_time_ns": _described(_OPTIONAL_INT, "Log time of the after-images, or null."),
            "flags": _described(_STRINGS, "Anomalies, e.g. simulation warnings; empty if none."),
        },
    ),
    {
        "object_image_time_ns": _described(
            _OPTIONAL_INT,
            "Optional (since 1.1): log time of this grasp's object image on "
            "/camera/object/{depth,color} (semantic grasping, thesis 5.5.1); absent or null "
            "when none was taken.",
        ),
        "executed_pose": _described(
            {**_POSE, "type": ["object", "null"]},
            "Optional (since 1.3): the measured tool centre point in the action's bin frame "
            "where the primitive acted (grasp: when the fingers start to close; shift: when "
            "the push starts; place: when the fingers open); absent or null if not measured.",
        ),
    },
)
EPISODE_SCHEMA = _titled(
    "cell.Episode",
    "Start or end of an episode: a run of actions on one task in one scene.",
    {
        "episode_index": _INT,
        "task": _STRING,
        "scene": _STRING,
        "event": {"type": "string", "enum": ["start", "end"]},
        "goal_image_time_ns": _described(_OPTIONAL_INT, "Log time of the goal images, or null."),
        "reason": _described(_OPTIONAL_STRING, "Why the episode ended, null at its start."),
    },
)
GRIPPER_SCHEMA = _titled(
    "cell.GripperState",
    "The gripper, sampled during motions.",
    {
        "width_m": _described(_NUMBER, "Jaw opening, metres."),
        "force_n": _described(_NUMBER, "Wrist force magnitude, newtons."),
        "pose": _described(_POSE, "Tool centre point in the scene's bin frame."),
        "phase": _described(_STRING, "Phase of the action, e.g. approach, close, lift."),
    },
)
_OBJECT_STATE = _object(
    "One object and its pose.",
    {
        "id": _INT,
        "name": _STRING,
        "object_set": _STRING,
        "shape": _STRING,
        "object_class": _described(
            _STRING, "Its class in a semantic object set (section 5.5), else empty."
        ),
        "scene": _described(_OPTIONAL_STRING, "The bin it lies in, null outside the bins."),
        "position": {
            "type": "array",
            "description": "[x, y, z] metres, world frame.",
            "items": _NUMBER,
            "minItems": 3,
            "maxItems": 3,
        },
        "quaternion": {
            "type": "array",
            "description": "[w, x, y, z] orientation in the world frame.",
            "items": _NUMBER,
            "minItems": 4,
            "maxItems": 4,
        },
    },
)
GROUND_TRUTH_SCHEMA = _titled(
    "sim.GroundTruth",
    "SIMULATION-ONLY ground truth, absent on real cells: never an input of learning.",
    {
        "event": _described(_STRING, "When it was taken, e.g. reset, before, after."),
        "action_id": _described(_OPTIONAL_INT, "The action it belongs to, or null."),
        "held_object_ids": {"type": "array", "items": _INT},
        "objects": {"type": "array", "items": _OBJECT_STATE},
    },
)
PROJECTION_SCHEMA = _titled(
    "camera.Projection",
    "How the camera's pixels map to its scene's bin frame (pipeline.geometry).",
    {
        "projection": {"type": "string", "enum": [ORTHOGRAPHIC]},
        "width_px": _INT,
        "height_px": _INT,
        "pixel_size_m": _described(_NUMBER, "Metres per pixel."),
        "height_m": _described(_NUMBER, "Camera height above the bin floor, metres."),
    },
)

JSON_SCHEMAS: dict[str, dict] = {
    ACTION_TOPIC: ACTION_SCHEMA,
    RESULT_TOPIC: RESULT_SCHEMA,
    EPISODE_TOPIC: EPISODE_SCHEMA,
    GRIPPER_TOPIC: GRIPPER_SCHEMA,
    GROUND_TRUTH_TOPIC: GROUND_TRUTH_SCHEMA,
}
"""Schema of each topic that :meth:`LogWriter.write_json` writes."""

_JSON_TYPES: dict[str, type | tuple[type, ...]] = {
    "object": dict,
    "array": list,
    "string": str,
    "integer": int,
    "number": (int, float),
    "boolean": bool,
    "null": type(None),
}


def _has_type(value: Any, type_name: str) -> bool:
    """Whether ``value`` is of JSON type ``type_name`` (a bool is not a number)."""
    if isinstance(value, bool) and type_name in ("integer", "number"):
        return False
    return isinstance(value, _JSON_TYPES[type_name])


def validate_json(value: Any, schema: dict, where: str = "payload") -> None:
    """Check ``value`` against the subset of JSON Schema used here; ValueError naming the field.

    Supports ``type`` (one or a list), ``enum``, ``required``, ``properties``,
    ``additionalProperties`` (a schema), ``items``, ``minItems`` and ``maxItems``.
    """
    types = schema.get("type")
    if types is not None:
        names = [types] if isinstance(types, str) else types
        if not any(_has_type(value, name) for name in names):
            raise ValueError(f"{where}: expected {' or '.join(names)}, got {value!r}")
    if "enum" in schema and value not in schema["enum"]:
        raise ValueError(f"{where}: expected one of {schema['enum']}, got {value!r}")
    if isinstance(value, dict):
        _validate_object(value, schema, where)
    elif isinstance(value, list):
        _validate_array(value, schema, where)


def _validate_object(value: dict, schema: dict, where: str) -> None:
    missing = [key for key in schema.get("required", ()) if key not in value]
    if missing:
        raise ValueError(f"{where}: missing required keys {missing}")
    properties = schema.get("properties", {})
    extra = schema.get("additionalProperties", {})
    for key, item in value.items():
        validate_json(item, properties.get(key, extra), f"{where}.{key}")


def _validate_array(value: list, schema: dict, where: str) -> None:
    if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
        raise ValueError(f"{where}: {len(value)} items outside the allowed count")
    for index, item in enumerate(value):
        validate_json(item, schema.get("items", {}), f"{where}[{index}]")
