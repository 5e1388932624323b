"""One writer per stage folder: real `mcplan stage` processes on one output folder, and the lock held by this one."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from filelock import FileLock

from mcplan.artifacts import MANIFEST, folder_lock, lock_holder, read_manifest
from flows.server import STARTUP_LOCK
from mcplan.config import PROJECT_ROOT
from helpers.ingest_files import write_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("lock") / "demo"
    write_demo(folder, duration_s=4.0)
    return folder


def _start(demo: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mcplan.cli", "stage", "ingest", str(demo), "--out", str(out),
                             *extra], cwd=PROJECT_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT)})


def _finish(process: subprocess.Popen) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=300)
    return process.returncode, out, err


def _artifacts(stage_dir: Path) -> dict[str, bytes]:
    """Every file of the stage folder but the manifest (which holds the run's timings)."""
    return {p.name: p.read_bytes() for p in sorted(stage_dir.iterdir()) if p.name != MANIFEST}


@pytest.fixture(scope="module")
def single_run(demo, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("single")
    code, _, err = _finish(_start(demo, out))
    assert code == 0, err
    return out / "ingest"


def test_two_runs_started_together_both_succeed_and_write_what_one_run_writes(demo, single_run, tmp_path):
    runs = [_start(demo, tmp_path), _start(demo, tmp_path)]
    results = [_finish(p) for p in runs]
    assert [code for code, _, _ in results] == [0, 0], [err for _, _, err in results]
    assert not any("Traceback" in err for _, _, err in results)
    # one ran; the other waited for it and found the stage current
    assert sorted("up to date" in out for _, out, _ in results) == [False, True]
    assert _artifacts(tmp_path / "ingest") == _artifacts(single_run)
    assert read_manifest(tmp_path / "ingest")["outputs"] == read_manifest(single_run)["outputs"]
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["ingest"]  # no temporary folder left


def test_no_wait_exits_2_naming_the_holder_and_leaves_the_folder_alone(demo, single_run, tmp_path):
    out = tmp_path / "out"
    assert _finish(_start(demo, out))[0] == 0
    before = _artifacts(out / "ingest")
    with folder_lock(out / "ingest"):
        assert lock_holder(out / "ingest").startswith(f"pid {os.getpid()} on {socket.gethostname()} (")
        code, stdout, err = _finish(_start(demo, out, "--no-wait", "--force"))
    assert code == 2
    assert f"{out / 'ingest'} is being written by pid {os.getpid()} on {socket.gethostname()}" in err
    assert "--no-wait" in err and "Traceback" not in err and stdout == ""
    assert _artifacts(out / "ingest") == before


def test_a_waiting_run_says_who_it_waits_for_then_finds_the_stage_current(demo, single_run, tmp_path):
    out = tmp_path / "out"
    assert _finish(_start(demo, out))[0] == 0
    with folder_lock(out / "ingest"):
        waiting = _start(demo, out)
        notice = next((line for line in waiting.stderr if line.startswith("waiting")), "")  # after 2 s
        assert notice.startswith(f"waiting for {out / 'ingest'}: it is being written by pid {os.getpid()}"), notice
        assert waiting.poll() is None           # still blocked on the lock this process holds
    code, stdout, err = _finish(waiting)
    assert code == 0, err
    assert stdout.startswith(f"ingest: up to date -> {out / 'ingest'}")
    assert _artifacts(out / "ingest") == _artifacts(single_run)


def _env_without_prefect_server(prefect_home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    return {**env, "PYTHONPATH": str(PROJECT_ROOT), "PREFECT_HOME": str(prefect_home)}


def _start_run(demo: Path, out: Path, prefect_home: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mcplan.cli", "run", str(demo), "--out", str(out),
                             "--until", "ingest"], cwd=PROJECT_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env_without_prefect_server(prefect_home))


@pytest.mark.slow  # two Prefect servers
def test_two_flow_runs_on_a_new_prefect_home_both_succeed(demo, single_run, tmp_path):
    """Both runs start an embedded Prefect server on one new SQLite database: they start one after the other
    (two servers creating it at once failed with "no such index"), then both find or write the same stage."""
    home, out = tmp_path / "prefect", tmp_path / "out"
    runs = [_start_run(demo, out, home), _start_run(demo, out, home)]
    results = [_finish(p) for p in runs]
    for code, _, err in results:
        assert code == 0, err
        assert "Traceback" not in err and "Error" not in err, err
    assert sorted(line.split()[1] for _, stdout, _ in results for line in stdout.splitlines()
                  if line.startswith("ingest ")) == ["cached", "ran"]
    assert _artifacts(out / "ingest") == _artifacts(single_run)


@pytest.mark.slow  # a Prefect server
def test_a_flow_run_starts_its_prefect_server_only_when_no_other_is_starting(demo, single_run, tmp_path):
    home, out = tmp_path / "prefect", tmp_path / "out"
    home.mkdir()
    with FileLock(home / STARTUP_LOCK):  # another run's server is starting
        run = _start_run(demo, out, home)
        notice = next((line for line in run.stderr if line.startswith("waiting")), "")  # after 2 s
        assert notice.startswith(f"waiting for another run's Prefect server to start on {home}"), notice
        assert run.poll() is None and not (out / "ingest").exists()
    code, stdout, err = _finish(run)
    assert code == 0, err
    assert ["ingest", "ran"] in [line.split()[:2] for line in stdout.splitlines()], stdout
    assert _artifacts(out / "ingest") == _artifacts(single_run)
