"""The HTML report: its pictures of every contact stage, the first failure, the video, and the page in headless Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from helpers.offscreen import needs_gl
from mcplan.artifacts import write_json_atomic, write_parquet
from mcplan.report import build_report, write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


# a standing demonstrator: Xsens segment origins (m, obstacle frame), the Pelvis 0.9 m in front of the obstacle
STANDING = {"Pelvis": (-0.9, 0.0, 0.95), "L5": (-0.9, 0.0, 1.05), "L3": (-0.9, 0.0, 1.15), "T12": (-0.9, 0.0, 1.25),
            "T8": (-0.9, 0.0, 1.35), "Neck": (-0.9, 0.0, 1.5), "Head": (-0.9, 0.0, 1.6),
            "RightShoulder": (-0.9, -0.05, 1.45), "RightUpperArm": (-0.9, -0.2, 1.45),
            "RightForeArm": (-0.9, -0.22, 1.15), "RightHand": (-0.9, -0.22, 0.9),
            "LeftShoulder": (-0.9, 0.05, 1.45), "LeftUpperArm": (-0.9, 0.2, 1.45),
            "LeftForeArm": (-0.9, 0.22, 1.15), "LeftHand": (-0.5, 0.22, 0.66),
            "RightUpperLeg": (-0.9, -0.1, 0.92), "RightLowerLeg": (-0.9, -0.1, 0.5), "RightFoot": (-0.9, -0.1, 0.08),
            "RightToe": (-0.75, -0.1, 0.02), "LeftUpperLeg": (-0.9, 0.1, 0.92), "LeftLowerLeg": (-0.9, 0.1, 0.5),
            "LeftFoot": (-0.9, 0.1, 0.08), "LeftToe": (-0.75, 0.1, 0.02)}


def _standing_robot_columns(robot, x: float = -0.3) -> dict:
    q = robot.home_q()
    columns = {"base_x": x, "base_y": 0.0, "base_z": float(q[2]), "base_qw": 1.0, "base_qx": 0.0, "base_qy": 0.0,
               "base_qz": 0.0}
    columns.update({name: float(q[robot.q_index[name]]) for name in robot.joint_names})
    return columns


def _fake_postures(robot) -> pd.DataFrame:
    rows = []
    for stage, contacts in enumerate((["LFoot", "RFoot"], ["LFoot", "RFoot", "LHand"])):
        row = {"contact_stage": stage, "contacts": contacts, "added": contacts[2:], "stability_margin_n": 30.0 + stage,
               **_standing_robot_columns(robot)}
        for link, point in {"LFoot": (-0.3, 0.09, 0.0), "RFoot": (-0.3, -0.09, 0.0), "LHand": (0.05, 0.12, 0.25)}.items():
            for axis, value in zip("xyz", point):
                row[f"target_{link}_{axis}"] = value if link in contacts else np.nan
                row[f"force_{link}_{axis}"] = (140.0 if axis == "z" else 0.0) if link in contacts else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _fake_outputs(out, robot=None, video: bool = False):
    """A demo output folder as the stages leave it, small: contacts and validate always; with ``robot`` also the
    demo folder, ingest's segments and postures (what the pictures need); with ``video`` a real sim.mp4."""
    demo = out.parent / f"{out.name}-demo"
    demo.mkdir(parents=True, exist_ok=True)
    (demo / "scene.yaml").write_text("human:\n  obstacle:\n    size: [0.8, 3.8, 0.65]\n"
                                     "robot:\n  obstacle:\n    size: [0.8, 1.2, 0.25]\n")
    manifest = {"status": "ok", "demo": "fake", "demo_dir": str(demo),
                "params": {"robot_scene": {"obstacle": {"size": [0.8, 1.2, 0.25]}}}}
    contacts = out / "contacts"
    contacts.mkdir(parents=True)
    t = np.arange(0, 4, 0.01)
    rows = []
    for link, (on, off) in {"LFoot": (0, 4), "RFoot": (0, 4), "LHand": (1.2, 4)}.items():
        rows.append(pd.DataFrame({"time_s": t, "link": link, "in_contact": (t >= on) & (t < off),
                                  "surface": "floor", "distance_m": 0.0, "speed_mps": 0.0}))
    write_parquet(pd.concat(rows), contacts / "contacts.parquet", metadata={"stage": "contacts"})
    write_parquet(pd.DataFrame({"contact_stage": [0, 1], "t_start": [0.0, 1.2], "t_end": [1.2, 4.0],
                                "contacts": [["LFoot", "RFoot"], ["LFoot", "RFoot", "LHand"]],
                                "added": [[], ["LHand"]]}),
                  contacts / "contact_stages.parquet", metadata={"stage": "contacts"})
    write_parquet(pd.DataFrame({"contact_stage": [1], "link": ["LHand"], "surface": ["obstacle_top"],
                                "x": [0.1], "y": [0.2], "z": [0.65]}),
                  contacts / "contact_points.parquet", metadata={"stage": "contacts"})
    write_json_atomic(contacts / "manifest.json", {**manifest, "stage": "contacts"})
    robot_dir = out / "robot_h0.250"
    validate = robot_dir / "validate"
    validate.mkdir(parents=True)
    write_json_atomic(validate / "validation.json", {"verdict": "fail", "failed": ["max_penetration", "support_slip"],
        "contact_stages": [{"contact_stage": 0, "time_s": 0.5, "passed": True, "contacts": [
                               {"link": "LFoot", "surface": "floor", "force_n": 140.0, "distance_m": 0.001}]},
                           {"contact_stage": 1, "time_s": 1.5, "passed": True, "contacts": [
                               {"link": "LHand", "surface": "obstacle_top", "force_n": 20.0, "distance_m": 0.002}]}],
        "criteria": {
        "no_fall": {"value": 0.03, "threshold": 0.1, "passed": True},
        "max_penetration": {"value": 0.009, "threshold": 0.005, "passed": False, "unit": "m"},
        "support_slip": {"value": 0.0137, "threshold": 0.01, "passed": False, "detail": {"largest_slides": [
            {"link": "RElbow", "contact_stage": 8, "phase": "settle", "time_s": [173.07, 186.32], "slide_m": 0.01254}]}}}})
    write_parquet(_fake_sim(robot), validate / "sim.parquet", metadata={"stage": "validate"})
    write_json_atomic(validate / "manifest.json", {**manifest, "stage": "validate"})
    if video:
        _write_video(validate / "sim.mp4")
    if robot is None:
        return
    ingest = out / "ingest"
    ingest.mkdir()
    segments = {"time_s": t}
    for name, (x, y, z) in STANDING.items():
        segments.update({f"{name}_x": np.full(len(t), x), f"{name}_y": np.full(len(t), y), f"{name}_z": np.full(len(t), z)})
    write_parquet(pd.DataFrame(segments), ingest / "xsens_segments.parquet", metadata={"stage": "ingest"})
    write_json_atomic(ingest / "manifest.json", {**manifest, "stage": "ingest"})
    postures = robot_dir / "postures"
    postures.mkdir()
    write_parquet(_fake_postures(robot), postures / "postures.parquet", metadata={"stage": "postures"})
    write_json_atomic(postures / "manifest.json", {**manifest, "stage": "postures"})


def _write_video(path, frames: int = 25):
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), (64, 48), fps=25, codec="libx264", pix_fmt_out="yuv420p",
                                         macro_block_size=8)
    writer.send(None)
    for k in range(frames):
        writer.send(np.full((48, 64, 3), 10 * k, np.uint8))
    writer.close()


def _fake_sim(robot=None) -> pd.DataFrame:
    """2 s at 100 Hz: the left foot loaded throughout and sliding at 5 mm/s during the second second; 9 mm of
    penetration from 0.8 s; with ``robot``, COMAN standing still."""
    from schemas import LINKS

    t = np.round(np.arange(0, 2.0001, 0.01), 9)
    columns = {"time_s": t, "contact_stage": (t >= 1.0).astype(np.int32)}
    for link in LINKS:
        columns.update({f"force_{link}_n": 0.0, f"friction_{link}_n": 0.0, f"slide_{link}_mps": 0.0})
    columns["force_LFoot_n"] = np.full(len(t), 140.0)
    columns["friction_LFoot_n"] = np.where(t >= 1.0, 70.0, 0.0)
    columns["slide_LFoot_mps"] = np.where(t >= 1.0, 0.005, 0.0)
    columns["penetration_m"] = np.where(t >= 0.8, 0.009, 0.0)
    if robot is not None:
        columns.update({k: np.full(len(t), v) for k, v in _standing_robot_columns(robot).items()})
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
    _fake_outputs(tmp_path / "out")
    page = build_report(tmp_path / "out")
    assert "Verdict: <b>fail</b>" in page and "max_penetration" in page
    assert "<td>RElbow</td><td>8 settle</td><td>173.07–186.32</td><td>12.5</td>" in page  # where it slid
    from mcplan.report import slide_table
    assert slide_table({"support_slip": {"value": 0.001}}) == ""   # a validation.json from before the ranking
    assert "not available: run the postures stage" in page
    assert "pictures skipped: run the postures stage" in page and "class='picture'" not in page
    assert page.count("class='figure'") == 3  # contact sequences, contact timeline, simulated contacts


def test_the_first_failure_is_the_earliest_instant_a_failed_criterion_is_violated():
    from mcplan.report import first_failure

    sim = pd.DataFrame({"time_s": np.arange(0, 30, 0.5), "base_error_m": np.r_[np.zeros(50), np.full(10, 0.2)]})
    criteria = {
        "support_slip": {"passed": False, "threshold": 0.01, "detail": {"largest_slides": [
            {"time_s": [5.0, 7.0], "slide_m": 0.005}, {"time_s": [10.0, 12.0], "slide_m": 0.02}]}},
        "contact_fidelity_position": {"passed": False, "threshold": 0.02, "detail": {"contact_stage": 3}},
        "unplanned_contact": {"passed": False, "threshold": 5.0, "detail": {"time_s": 15.0}},
        "no_fall_base_position": {"passed": False, "threshold": 0.1, "detail": {"time_s": 29.5}},
        "tracking_error": {"passed": True, "threshold": 0.03}}
    stages = [{"contact_stage": 2, "time_s": 18.0, "passed": True}, {"contact_stage": 3, "time_s": 20.0, "passed": False}]
    validation = {"verdict": "fail", "criteria": criteria, "contact_stages": stages,
                  "failed": [n for n, c in criteria.items() if not c["passed"]]}
    assert first_failure(validation, sim) == (12.0, "support_slip")  # the end of the slide past 10 mm
    del criteria["support_slip"]
    validation["failed"].remove("support_slip")
    assert first_failure(validation, sim) == (15.0, "unplanned_contact")
    del criteria["unplanned_contact"]
    validation["failed"].remove("unplanned_contact")
    assert first_failure(validation, sim) == (20.0, "contact_fidelity_position")  # the first failed mid-hold
    del criteria["contact_fidelity_position"]
    validation["failed"].remove("contact_fidelity_position")
    assert first_failure(validation, sim) == (25.0, "no_fall_base_position")  # first sample over 0.1 m
    assert first_failure({**validation, "verdict": "pass", "failed": []}, sim) is None


@needs_gl
def test_the_report_shows_each_contact_stage_demonstrated_planned_and_simulated(tmp_path, robot):
    out = tmp_path / "out"
    _fake_outputs(out, robot)
    page = build_report(out)
    for source, views in (("demonstration", 1), ("plan", 2), ("physics", 2)):
        for stage in (0, 1):
            assert page.count(f"data-source='{source}' data-contact-stage='{stage}'") == views, (source, stage)
    assert "C1: LFoot RFoot LHand · margin 31 N" in page
    assert ("<tr><th>demonstration</th><th>plan, side</th><th>plan, three quarter</th>"
            "<th>physics at mid-hold, side</th><th>physics at mid-hold, three quarter</th></tr>") in page
    assert "The first failure is <b>max_penetration</b> at t = 0.80 s" in page  # the sim's first sample over 5 mm
    assert page.index("Where the plan fails") < page.index("Contact timeline")  # failure first
    assert page.count("data-source='failure'") == 2
    assert "class='preview'" in page and "<video" not in page  # no sim.mp4: an animated preview
    images = re.findall(r"data-source='plan'[^>]*src='data:image/png;base64,([^']+)'", page)
    from PIL import Image
    import base64
    import io
    sizes = {Image.open(io.BytesIO(base64.b64decode(i))).size for i in images}
    assert sizes == {(400, 300)}                       # report.image_size
    _write_video(out / "robot_h0.250" / "validate" / "sim.mp4")
    with_video = build_report(out, tmp_path / "elsewhere" / "report.html")
    assert "<video id='sim-video' controls preload='metadata' src='../out/robot_h0.250/validate/sim.mp4'>" in with_video
    assert "class='preview'" not in with_video


def test_without_offscreen_opengl_the_report_says_its_pictures_were_skipped(tmp_path, robot, monkeypatch):
    out = tmp_path / "out"
    _fake_outputs(out, robot)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    page = build_report(out)
    assert "pictures skipped: the report&#x27;s pictures renders offscreen: MUJOCO_GL must be one of egl, osmesa" in page
    assert "class='picture'" not in page and page.count("class='figure'") >= 4  # the plots are still there


def _chromium(tmp_path, url: str, *flags: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'chromium-profile'}", "--virtual-time-budget=8000", *flags, url],
        capture_output=True, text=True, timeout=180)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (make test installs it)")
@needs_gl
def test_report_renders_every_picture_and_the_video_in_headless_chromium(tmp_path, robot):
    out = tmp_path / "out"
    _fake_outputs(out, robot, video=True)
    path = write_report(out)
    result = _chromium(tmp_path, path.as_uri(), "--dump-dom")
    assert result.returncode == 0, result.stderr[-2000:]
    body = re.search(r"<body[^>]*>", result.stdout).group(0)
    data = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body))
    assert int(data["figures"]) > 10 and data["rendered"] == data["figures"], data  # every image decoded
    assert data["errors"] == "0", data["error-text"]
    assert float(data["video-duration"]) == pytest.approx(1.0, abs=0.1)  # sim.mp4: 25 frames at 25 fps
    for source, views in (("demonstration", 1), ("plan", 2), ("physics", 2)):
        assert result.stdout.count(f'data-source="{source}"') == 2 * views   # two contact stages
    assert "Uncaught" not in result.stderr
    shot = tmp_path / "report.png"
    result = _chromium(tmp_path, path.as_uri(), f"--screenshot={shot}", "--window-size=1400,2400")
    assert result.returncode == 0, result.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000


@needs_gl
def test_pictures_of_unchanged_artifacts_are_reused_and_redrawn_when_an_artifact_changes(tmp_path, robot, monkeypatch):
    from mcplan import pictures
    from mcplan.report import PICTURE_CACHE

    out = tmp_path / "out"
    _fake_outputs(out, robot)
    first = build_report(out)
    assert len(list((out / PICTURE_CACHE).glob("*.pickle"))) == 1
    drawn = []
    original = pictures.plan_pictures
    monkeypatch.setattr(pictures, "plan_pictures", lambda *a: drawn.append(1) or original(*a))
    assert build_report(out) == first and drawn == []           # nothing changed: nothing drawn
    manifest = json.loads((out / "robot_h0.250" / "postures" / "manifest.json").read_text())
    manifest["outputs"] = {"postures.parquet": "another digest"}
    write_json_atomic(out / "robot_h0.250" / "postures" / "manifest.json", manifest)
    build_report(out)
    assert drawn == [1] and len(list((out / PICTURE_CACHE).glob("*.pickle"))) == 1  # redrawn, the old ones gone
