"""The HTML report, loaded in a real headless browser: every figure must render."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from mcplan.artifacts import write_json_atomic, write_parquet
from mcplan.report import build_report, write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _fake_outputs(out):
    contacts = out / "contacts"
    contacts.mkdir(parents=True)
    t = np.arange(0, 4, 0.01)
    rows = []
    for link, (on, off) in {"LFoot": (0, 4), "RFoot": (0, 4), "LHand": (1.2, 4)}.items():
        rows.append(pd.DataFrame({"time_s": t, "link": link, "in_contact": (t >= on) & (t < off),
                                  "surface": "floor", "distance_m": 0.0, "speed_mps": 0.0}))
    write_parquet(pd.concat(rows), contacts / "contacts.parquet", metadata={"stage": "contacts"})
    write_parquet(pd.DataFrame({"contact_stage": [0, 1], "t_start": [0.0, 1.2], "t_end": [1.2, 4.0]}),
                  contacts / "contact_stages.parquet", metadata={"stage": "contacts"})
    write_json_atomic(contacts / "manifest.json", {"stage": "contacts", "status": "ok", "demo": "fake"})
    validate = out / "robot_h0.250" / "validate"
    validate.mkdir(parents=True)
    write_json_atomic(validate / "validation.json", {"verdict": "fail", "criteria": {
        "no_fall": {"value": 0.03, "threshold": 0.1, "passed": True},
        "penetration_m": {"value": 0.009, "threshold": 0.005, "passed": False},
        "support_slip": {"value": 0.0137, "threshold": 0.01, "passed": False, "detail": {"largest_slides": [
            {"link": "RElbow", "contact_stage": 8, "phase": "settle", "time_s": [173.07, 186.32], "slide_m": 0.01254}]}}}})
    write_parquet(_fake_sim(), validate / "sim.parquet", metadata={"stage": "validate"})
    write_json_atomic(validate / "manifest.json", {"stage": "validate", "status": "ok", "demo": "fake"})


def _fake_sim() -> pd.DataFrame:
    """2 s at 100 Hz: the left foot loaded throughout and sliding at 5 mm/s during the second second."""
    from schemas import LINKS

    t = np.round(np.arange(0, 2.0001, 0.01), 9)
    columns = {"time_s": t, "contact_stage": (t >= 1.0).astype(np.int32)}
    for link in LINKS:
        columns.update({f"force_{link}_n": 0.0, f"friction_{link}_n": 0.0, f"slide_{link}_mps": 0.0})
    columns["force_LFoot_n"] = np.full(len(t), 140.0)
    columns["friction_LFoot_n"] = np.where(t >= 1.0, 70.0, 0.0)
    columns["slide_LFoot_mps"] = np.where(t >= 1.0, 0.005, 0.0)
    return pd.DataFrame(columns)


def test_contact_traces_integrate_the_sliding_speed():
    from mcplan.report import contact_traces

    traces = contact_traces(_fake_sim())
    assert list(traces) == ["LFoot"]              # the only link that touched
    slid = traces["LFoot"].set_index("time_s")["slid_mm"]
    assert slid.loc[1.0] == pytest.approx(0.0, abs=1e-9)
    assert slid.loc[2.0] == pytest.approx(5.0, abs=1e-6)  # 5 mm/s over 1 s
    assert traces["LFoot"]["friction_n"].max() == 70.0
    older = contact_traces(_fake_sim().drop(columns=[c for c in _fake_sim() if c.startswith("friction_")]))
    assert older["LFoot"]["friction_n"].isna().all()   # a sim.parquet from before friction was measured


def test_report_contains_what_exists_and_says_what_is_missing(tmp_path):
    _fake_outputs(tmp_path)
    page = build_report(tmp_path)
    assert page.count("<img") == 2  # the contact timeline and the simulated contacts
    assert "Verdict: <b>fail</b>" in page and "penetration_m" in page
    assert "<td>RElbow</td><td>8 settle</td><td>173.07–186.32</td><td>12.5</td>" in page  # where it slid
    from mcplan.report import slide_table
    assert slide_table({"support_slip": {"value": 0.001}}) == ""   # a validation.json from before the ranking
    assert "not available: run the postures stage" in page


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (make test installs it)")
def test_report_renders_every_figure_in_headless_chromium(tmp_path):
    _fake_outputs(tmp_path)
    path = write_report(tmp_path)
    result = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'chromium-profile'}", "--virtual-time-budget=5000", "--dump-dom",
         path.as_uri()], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    body = re.search(r"<body[^>]*>", result.stdout).group(0)
    figures = int(re.search(r'data-figures="(\d+)"', body).group(1))
    rendered = int(re.search(r'data-rendered="(\d+)"', body).group(1))
    assert figures == 2 and rendered == figures
