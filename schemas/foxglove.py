"""JSON Schemas of the Foxglove well-known message types the project writes to MCAP.

Foxglove (and Rerun's MCAP loader) recognise a channel by its schema *name*
(``foxglove.FrameTransforms`` ...) with ``jsonschema`` encoding; the schema
bodies below describe the fields the project fills, following Foxglove's
published message definitions.
"""

from __future__ import annotations

import json

_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                          "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"}}

_FRAME_TRANSFORM = {
    "type": "object",
    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
                   "translation": _VEC3, "rotation": _QUAT},
}

_PRIMITIVE_BASE = {"pose": _POSE, "color": _COLOR}

SCHEMAS = {
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms",
        "type": "object",
        "properties": {"transforms": {"type": "array", "items": _FRAME_TRANSFORM}},
    },
    "foxglove.JointStates": {
        "title": "foxglove.JointStates",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "joints": {"type": "array", "items": {"type": "object", "properties": {
                "name": {"type": "string"}, "position": {"type": "number"}, "velocity": {"type": "number"},
                "effort": {"type": "number"}}}},
        },
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": _TIME, "type": {"type": "integer"}, "id": {"type": "string"}}}},
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": _TIME,
                "frame_id": {"type": "string"},
                "id": {"type": "string"},
                "lifetime": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_locked": {"type": "boolean"},
                "cubes": {"type": "array", "items": {"type": "object", "properties": {**_PRIMITIVE_BASE, "size": _VEC3}}},
                "spheres": {"type": "array", "items": {"type": "object", "properties": {**_PRIMITIVE_BASE, "size": _VEC3}}},
                "cylinders": {"type": "array", "items": {"type": "object", "properties": {
                    **_PRIMITIVE_BASE, "size": _VEC3, "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"}}}},
                "arrows": {"type": "array", "items": {"type": "object", "properties": {
                    **_PRIMITIVE_BASE, "shaft_length": {"type": "number"}, "shaft_diameter": {"type": "number"},
                    "head_length": {"type": "number"}, "head_diameter": {"type": "number"}}}},
                "lines": {"type": "array", "items": {"type": "object", "properties": {
                    "type": {"type": "integer"}, "pose": _POSE, "thickness": {"type": "number"},
                    "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": _VEC3},
                    "color": _COLOR}}},
                "texts": {"type": "array", "items": {"type": "object", "properties": {
                    "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
                    "scale_invariant": {"type": "boolean"}, "color": _COLOR, "text": {"type": "string"}}}},
            }}},
        },
    },
}


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], sort_keys=True, separators=(",", ":")).encode()
