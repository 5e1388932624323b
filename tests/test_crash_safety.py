"""Crash safety and determinism.

A stage killed with SIGKILL at any point leaves its folder either as the old
complete one or the new complete one — never a half-written artifact — and
the next run completes with the same digests as an uninterrupted run.  Two
runs from scratch give byte-identical artifacts (no wall-clock time inside): ingest, contacts, retarget and
postures here, transitions and validate in test_transitions.py.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import corpus
from mcplan.artifacts import read_manifest, sha256_file
from stages.runner import run_stage

pytestmark = pytest.mark.slow  # the recording stages of the sample demo, run again and again
RECORDING = ("ingest", "contacts", "retarget")


def _outputs(stage_dir: Path) -> dict[str, str]:
    return read_manifest(stage_dir)["outputs"]


def _complete(stage_dir: Path) -> bool:
    """The folder holds a manifest and exactly the files it lists, each with its listed digest."""
    manifest = read_manifest(stage_dir)
    if manifest is None:
        return False
    files = {p.name for p in stage_dir.iterdir() if p.is_file()} - {"manifest.json"}
    return files == set(manifest["outputs"]) and all(
        sha256_file(stage_dir / name) == sha for name, sha in manifest["outputs"].items())


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return corpus.short_demo(tmp_path_factory.mktemp("crash") / "demo")


def test_two_runs_from_scratch_are_byte_identical(demo, tmp_path):
    """Recording stages and postures (the short demo's two stages); transitions and validate are checked the
    same way on a hand-made plan in test_transitions.py."""
    stages = RECORDING + ("postures",)
    digests = []
    for run in ("a", "b"):
        out = tmp_path / run
        digests.append({name: _outputs(run_stage(name, demo, out_root=out).stage_dir) for name in stages})
    assert digests[0] == digests[1]
    assert all(digests[0][name] for name in stages)


def test_sigkill_at_random_points_never_leaves_a_half_written_stage(demo, tmp_path):
    out = tmp_path / "out"
    reference = _outputs(run_stage("ingest", demo, out_root=out).stage_dir)
    command = [sys.executable, "-m", "mcplan.cli", "stage", "ingest", str(demo), "--out", str(out), "--force"]
    env = {**os.environ, "CI": "true"}
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env, timeout=300)
    duration = time.perf_counter() - t0

    rng = random.Random(7)
    for fraction in sorted(rng.uniform(0.2, 1.0) for _ in range(5)):
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        time.sleep(fraction * duration)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
        assert _complete(out / "ingest"), f"half-written ingest folder after a kill at {fraction:.2f} of the run"
        assert _outputs(out / "ingest") == reference

    # the next run completes (here: finds its artifacts current) with the digests of an uninterrupted run
    outcome = run_stage("ingest", demo, out_root=out)
    assert _outputs(outcome.stage_dir) == reference
    leftovers = [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".ingest.lock"]  # lock stays
    assert not leftovers, "temporary folders left behind"
