"""Fixtures shared across test modules.

``config`` is config/defaults.yaml, ``robot`` the COMAN model it describes
(models.load_robot caches one per parameter set).  ``pipeline`` runs the sample
demos through the stages once per test session (the stage runner's
content-digest cache makes a second request for the same stage a cheap check),
so every acceptance test reads the same artifacts instead of recomputing its
upstream.  Code shared by test modules (not fixtures) is in tests/helpers.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mcplan.config import load_config
from models import load_robot
from stages.runner import STAGE_ORDER, run_stage

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "data" / "raw"


@pytest.fixture(scope="module")
def config() -> dict:
    return load_config(None, ())


@pytest.fixture(scope="module")
def robot(config):
    return load_robot(config["model"])


class Pipeline:
    """Runs (demo, obstacle height) through the stages up to a given one, into one session folder."""

    def __init__(self, root: Path):
        self.root = root
        self._done: dict[tuple, Path | Exception] = {}

    def out_root(self, demo: str) -> Path:
        return self.root / demo

    def run(self, demo: str, until: str, obstacle_height: float | None = None) -> Path:
        """The artifact folder of stage ``until`` for ``demo``; a stage that fails fails every test needing it."""
        demo_dir = RAW / demo
        for name in STAGE_ORDER[: STAGE_ORDER.index(until) + 1]:
            key = (demo, obstacle_height, name)
            if key not in self._done:  # a failure is remembered too: it is not recomputed for every test
                try:
                    self._done[key] = run_stage(name, demo_dir, out_root=self.out_root(demo),
                                                obstacle_height=obstacle_height).stage_dir
                except Exception as exc:  # noqa: BLE001 - re-raised to every test that needs this stage
                    self._done[key] = exc
            if isinstance(self._done[key], Exception):
                raise self._done[key]
        return self._done[(demo, obstacle_height, until)]


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory) -> Pipeline:
    return Pipeline(tmp_path_factory.mktemp("pipeline"))

