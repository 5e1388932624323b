"""`mcplan run` with nothing to do answers from the manifests: no flow, Prefect not even imported."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers.ingest_files import write_demo
from mcplan.config import PROJECT_ROOT

pytestmark = pytest.mark.slow  # one flow run with a Prefect server

# runs the CLI in-process, then says whether anything of Prefect was imported
DRIVER = textwrap.dedent("""
    import sys
    from mcplan import cli
    code = cli.main(sys.argv[1:])
    print("PREFECT_IMPORTED" if any(m == "prefect" or m.startswith("prefect.") for m in sys.modules) else "NO_PREFECT")
    sys.exit(code)
""")


def _run(demo: Path, out: Path, home: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update({"PYTHONPATH": str(PROJECT_ROOT), "PREFECT_HOME": str(home)})
    return subprocess.run([sys.executable, "-c", DRIVER, "run", str(demo), "--out", str(out), "--until", "contacts",
                           *extra], cwd=PROJECT_ROOT, capture_output=True, text=True, env=env, timeout=300)


def _statuses(stdout: str) -> dict[str, str]:
    return {line.split()[0]: line.split()[1] for line in stdout.splitlines()
            if line.split()[:1] and line.split()[0] in ("ingest", "contacts")}


def test_an_up_to_date_run_prints_the_table_and_the_report_without_prefect(tmp_path):
    demo, out, home = tmp_path / "demo", tmp_path / "out", tmp_path / "prefect"
    write_demo(demo, duration_s=4.0)
    # the made-up motion touches nothing: tagged free, so the airborne-stage check lets it through
    (demo / "tags.csv").write_text("t_start,t_end,link,state,surface\n0.0,4.0,LFoot,free,\n")
    first = _run(demo, out, home)
    assert first.returncode == 0, first.stderr
    assert _statuses(first.stdout) == {"ingest": "ran", "contacts": "ran"}
    assert "PREFECT_IMPORTED" in first.stdout                 # something ran: the flow did it
    report = (out / "report.html").read_bytes()

    again = _run(demo, out, home)
    assert again.returncode == 0, again.stderr
    assert _statuses(again.stdout) == {"ingest": "cached", "contacts": "cached"}
    assert f"report: {out / 'report.html'}" in again.stdout
    assert "NO_PREFECT" in again.stdout and again.stderr == ""
    assert (out / "report.html").read_bytes() == report     # the page was current: not rewritten

    changed = _run(demo, out, home, "--set", "contacts.mcap_sphere_radius_m=0.05")
    assert changed.returncode == 0, changed.stderr
    assert _statuses(changed.stdout) == {"ingest": "cached", "contacts": "ran"}
    assert "PREFECT_IMPORTED" in changed.stdout

    forced = _run(demo, out, home, "--force")
    assert _statuses(forced.stdout) == {"ingest": "ran", "contacts": "ran"} and "PREFECT_IMPORTED" in forced.stdout
