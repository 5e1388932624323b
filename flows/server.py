"""The Prefect servers of a run.

Without PREFECT_API_URL every run starts a server of its own on PREFECT_HOME's
SQLite database, and a starting server creates or upgrades that database and
registers Prefect's block types: two runs starting together on a new
PREFECT_HOME both did, and one failed ("no such index").  Servers therefore
start one at a time, under a lock in PREFECT_HOME (``start_embedded_server()``
for a single run, ``prefect_server()`` for the sweep).

The embedded server keeps its state in SQLite inside one process; worker
processes (the sweep's Dask workers) must talk to a real server instead.
``prefect_server()`` uses the one in PREFECT_API_URL when set, and otherwise
starts one on a free loopback port (its database inside the project) and stops
it afterwards.  For real deployments point PREFECT_API_URL at a
PostgreSQL-backed server (README).
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from filelock import FileLock

from mcplan.artifacts import acquire_saying
from mcplan.errors import StageError

STARTUP_LOCK = ".server-startup.lock"  # in PREFECT_HOME


@contextlib.contextmanager
def _startup_lock(notice_after_s: float = 2.0):
    """Hold PREFECT_HOME's server-startup lock, saying on stderr after ``notice_after_s`` that the run waits."""
    home = Path(os.environ["PREFECT_HOME"])
    home.mkdir(parents=True, exist_ok=True)
    lock = FileLock(home / STARTUP_LOCK)
    acquire_saying(lock, notice_after_s,
                   lambda: f"waiting for another run's Prefect server to start on {home} (lock {lock.lock_file})")
    try:
        yield
    finally:
        lock.release()


def start_embedded_server() -> None:
    """Start this process's embedded Prefect server (the one its flows use) while no other run's is starting."""
    if os.environ.get("PREFECT_API_URL"):
        return
    from prefect.server.api.server import SubprocessASGIServer

    with _startup_lock():
        SubprocessASGIServer().start()  # Prefect's client reuses this instance


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(api_url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{api_url}/health", timeout=2) as response:
            return response.status == 200
    except OSError:
        return False


@contextlib.contextmanager
def prefect_server(timeout_s: float = 120.0):
    """Yield the API URL of a running Prefect server."""
    if os.environ.get("PREFECT_API_URL"):
        yield os.environ["PREFECT_API_URL"]
        return
    port = _free_port()
    api_url = f"http://127.0.0.1:{port}/api"
    log_path = Path(os.environ["PREFECT_HOME"]) / "server.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PREFECT_SERVER_ANALYTICS_ENABLED": "false", "PREFECT_UI_ENABLED": "false"}
    with _startup_lock(), open(log_path, "ab") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1", "--port", str(port),
             "--no-ui", "--analytics-off", "--no-services"],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        while not _healthy(api_url) and server.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
    try:
        if not _healthy(api_url):
            raise StageError(f"the Prefect server did not start (see {log_path})")
        previous = os.environ.get("PREFECT_API_URL")
        os.environ["PREFECT_API_URL"] = api_url
        try:
            yield api_url
        finally:
            if previous is None:
                os.environ.pop("PREFECT_API_URL", None)
            else:
                os.environ["PREFECT_API_URL"] = previous
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
