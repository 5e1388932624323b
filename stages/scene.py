"""scene.yaml: the human's obstacle and recordings, and the robot's obstacle.

Loaded and checked in one place; every stage reads the scene through
``load_scene`` so that a missing key is reported once, clearly, with the file.
"""

from __future__ import annotations

import copy
from pathlib import Path

from mcplan.config import load_yaml
from mcplan.errors import InputError

REQUIRED = {
    ("human", "body_height"): "number",
    ("human", "obstacle", "size"): "triple",
    ("robot", "obstacle", "size"): "triple",
}

# human.optitrack.up_axis has no default here: it depends on the marker file's format (stages/ingest)
DEFAULTS = {
    ("robot", "start_distance"): 0.22,
}


def _get(tree: dict, keys: tuple):
    node = tree
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _set(tree: dict, keys: tuple, value) -> None:
    node = tree
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    node[keys[-1]] = value


def load_scene(path: Path, *, obstacle_height: float | None = None) -> dict:
    """Parse and check scene.yaml; ``obstacle_height`` overrides ``robot.obstacle.size[2]``."""
    path = Path(path)
    if not path.is_file():
        raise InputError("required file is missing", file=path)
    scene = load_yaml(path)
    for keys, kind in REQUIRED.items():
        value = _get(scene, keys)
        dotted = ".".join(keys)
        if value is None:
            raise InputError(f"missing key '{dotted}'", file=path)
        if kind == "number" and not _is_positive_number(value):
            raise InputError(f"'{dotted}' must be a positive number, got {value!r}", file=path)
        if kind == "triple" and not (isinstance(value, list) and len(value) == 3
                                     and all(_is_positive_number(v) for v in value)):
            raise InputError(f"'{dotted}' must be three positive numbers [depth, width, height], got {value!r}",
                             file=path)
    for keys, value in DEFAULTS.items():
        if _get(scene, keys) is None:
            _set(scene, keys, value)
    scene = copy.deepcopy(scene)
    if obstacle_height is not None:
        if not _is_positive_number(obstacle_height):
            raise InputError(f"--obstacle-height must be positive, got {obstacle_height!r}")
        scene["robot"]["obstacle"]["size"][2] = float(obstacle_height)
    return scene


def robot_scene_name(scene: dict) -> str:
    """Folder name of the robot scene: ``robot_h0.250`` (obstacle height in m, three decimals)."""
    return f"robot_h{float(scene['robot']['obstacle']['size'][2]):.3f}"


def _is_positive_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 and value < 1e6
