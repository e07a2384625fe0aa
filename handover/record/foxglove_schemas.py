"""Foxglove's standard 3D schemas as JSON schemas, and the episode log's 3D topics.

Written here from Foxglove's published definitions (``foxglove/schemas``,
``schemas/jsonschema``: the same titles, field names and types, descriptions shortened):
``foxglove.FrameTransforms`` and ``foxglove.SceneUpdate`` with every primitive of
``foxglove.SceneEntity``. Foxglove recognises a channel by the schema's name; the messages
(:mod:`handover.record.foxglove_scene`) carry these fields.
"""

from __future__ import annotations

from typing import Any

from handover.record.schemas import Topic

_TIME: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_DURATION: dict[str, Any] = {
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}


def _numbers(title: str, description: str, names: str) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {name: {"type": "number"} for name in names},
    }


_VECTOR3 = _numbers("foxglove.Vector3", "A vector in 3D space", "xyz")
_POINT3 = _numbers("foxglove.Point3", "A point in 3D space", "xyz")
_QUATERNION = _numbers("foxglove.Quaternion", "A rotation in 3D space", "xyzw")
_COLOR = _numbers("foxglove.Color", "A color in RGBA format (each 0..1)", "rgba")
_POSE: dict[str, Any] = {
    "title": "foxglove.Pose",
    "description": "A position and orientation in 3D space",
    "type": "object",
    "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
}
_INDICES: dict[str, Any] = {"type": "array", "items": {"type": "integer", "minimum": 0}}


def _primitive(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": properties}


#: The primitive lists of a ``foxglove.SceneEntity``, by field name.
PRIMITIVES: dict[str, dict[str, Any]] = {
    "arrows": _primitive(
        "foxglove.ArrowPrimitive",
        "An arrow; identity orientation points along +x",
        {
            "pose": _POSE,
            "shaft_length": {"type": "number"},
            "shaft_diameter": {"type": "number"},
            "head_length": {"type": "number"},
            "head_diameter": {"type": "number"},
            "color": _COLOR,
        },
    ),
    "cubes": _primitive(
        "foxglove.CubePrimitive",
        "A cube (box) centred at its pose",
        {"pose": _POSE, "size": _VECTOR3, "color": _COLOR},
    ),
    "spheres": _primitive(
        "foxglove.SpherePrimitive",
        "A sphere (ellipsoid) centred at its pose; size is its diameter along each axis",
        {"pose": _POSE, "size": _VECTOR3, "color": _COLOR},
    ),
    "cylinders": _primitive(
        "foxglove.CylinderPrimitive",
        "A cylinder centred at its pose, its flat faces perpendicular to the z axis",
        {
            "pose": _POSE,
            "size": _VECTOR3,
            "bottom_scale": {"type": "number"},
            "top_scale": {"type": "number"},
            "color": _COLOR,
        },
    ),
    "lines": _primitive(
        "foxglove.LinePrimitive",
        "Points connected by lines",
        {
            "type": {
                "title": "foxglove.LineType",
                "oneOf": [
                    {"title": "LINE_STRIP", "const": 0},
                    {"title": "LINE_LOOP", "const": 1},
                    {"title": "LINE_LIST", "const": 2},
                ],
            },
            "pose": _POSE,
            "thickness": {"type": "number"},
            "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": _POINT3},
            "color": _COLOR,
            "colors": {"type": "array", "items": _COLOR},
            "indices": _INDICES,
        },
    ),
    "triangles": _primitive(
        "foxglove.TriangleListPrimitive",
        "A set of triangles",
        {
            "pose": _POSE,
            "points": {"type": "array", "items": _POINT3},
            "color": _COLOR,
            "colors": {"type": "array", "items": _COLOR},
            "indices": _INDICES,
        },
    ),
    "texts": _primitive(
        "foxglove.TextPrimitive",
        "A text label",
        {
            "pose": _POSE,
            "billboard": {"type": "boolean"},
            "font_size": {"type": "number"},
            "scale_invariant": {"type": "boolean"},
            "color": _COLOR,
            "text": {"type": "string"},
        },
    ),
    "models": _primitive(
        "foxglove.ModelPrimitive",
        "A 3D model file, from a URL or embedded",
        {
            "pose": _POSE,
            "scale": _VECTOR3,
            "color": _COLOR,
            "override_color": {"type": "boolean"},
            "url": {"type": "string"},
            "media_type": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    ),
}

FRAME_TRANSFORMS_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": {
                "title": "foxglove.FrameTransform",
                "description": "A transform between two reference frames in 3D space",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": _VECTOR3,
                    "rotation": _QUATERNION,
                },
            },
        }
    },
}

SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {
            "type": "array",
            "items": {
                "title": "foxglove.SceneEntityDeletion",
                "description": "Command to remove previously published entities",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "type": {
                        "title": "foxglove.SceneEntityDeletionType",
                        "oneOf": [
                            {"title": "MATCHING_ID", "const": 0},
                            {"title": "ALL", "const": 1},
                        ],
                    },
                    "id": {"type": "string"},
                },
            },
        },
        "entities": {
            "type": "array",
            "items": {
                "title": "foxglove.SceneEntity",
                "description": "A visual element in a 3D scene, made of primitives in one frame",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": _DURATION,
                    "frame_locked": {"type": "boolean"},
                    "metadata": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.KeyValuePair",
                            "type": "object",
                            "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
                        },
                    },
                    **{
                        name: {"type": "array", "items": schema}
                        for name, schema in PRIMITIVES.items()
                    },
                },
            },
        },
    },
}

TF = Topic("/tf", "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA, "every 10th cycle (50 Hz)")
SCENE_ARM = Topic(
    "/scene/arm",
    "foxglove.SceneUpdate",
    SCENE_UPDATE_SCHEMA,
    "once a second, and when the gripper's opening changed",
)
SCENE_HANDOVER = Topic(
    "/scene/handover", "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA, "every 10th cycle (50 Hz)"
)

#: The Foxglove topics, in the order the recorder registers them (after the log's own).
TOPICS: tuple[Topic, ...] = (TF, SCENE_ARM, SCENE_HANDOVER)
