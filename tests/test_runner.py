"""The stage runner: content-digest caching, invalidation, atomic folders, clear upstream errors."""

from __future__ import annotations

import os
import stat
import types

import pandas as pd
import pytest

from mcplan.artifacts import parquet_metadata, read_manifest, sha256_file
from mcplan.config import load_config
from mcplan.errors import InputError, UpstreamMissing
from stages import runner
from helpers.scenes import MINIMAL_SCENE

SCENE = MINIMAL_SCENE


def _fake_stages(calls):
    """Two tiny stages with the real module interface: 'ingest' reads a raw file, 'retarget' reads ingest."""

    def ingest_run(ctx):
        calls.append("ingest")
        text = ctx.raw("xsens.mvnx").read_text()
        ctx.write_parquet(pd.DataFrame({"time_s": [0.0, 0.01], "n": [len(text), ctx.params["scale"]]}),
                          "xsens_segments.parquet")
        return {"frames": 2}

    def retarget_run(ctx):
        calls.append("retarget")
        df = pd.read_parquet(ctx.upstream_file("ingest", "xsens_segments.parquet"))
        height = ctx.scene["robot"]["obstacle"]["size"][2]
        ctx.write_parquet(df.assign(h=height), "coman_joints.parquet")
        if ctx.params.get("explode"):
            raise RuntimeError("killed half-way")
        return {}

    return {
        "ingest": types.SimpleNamespace(CONSUMES={}, RAW_INPUTS=("scene.yaml", "xsens.mvnx"),
                                        PARAM_SECTIONS=("ingest",), run=ingest_run),
        "retarget": types.SimpleNamespace(CONSUMES={"ingest": ("xsens_segments.parquet",)}, RAW_INPUTS=("scene.yaml",),
                                          PARAM_SECTIONS=("retarget",), run=retarget_run),
    }


@pytest.fixture
def setup(tmp_path, monkeypatch):
    demo = tmp_path / "demo1"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    (demo / "xsens.mvnx").write_text("<mvnx/>")
    calls = []
    modules = _fake_stages(calls)
    monkeypatch.setattr(runner, "stage_module", lambda name: modules[name])
    monkeypatch.setattr(runner, "code_version", lambda name: "code-v1")
    defaults = tmp_path / "defaults.yaml"
    defaults.write_text("ingest:\n  scale: 1.0  # -\nretarget:\n  explode: false\n")
    config = lambda *sets: load_config(None, sets, defaults_path=defaults)  # noqa: E731
    return demo, tmp_path / "out", calls, config


def test_second_run_is_a_cache_hit_and_param_change_reruns_only_downstream(setup):
    demo, out, calls, config = setup
    first = runner.run_stage("ingest", demo, out_root=out, config=config())
    assert first.status == "ran" and first.stage_dir == out / "ingest"
    runner.run_stage("retarget", demo, out_root=out, config=config())
    assert calls == ["ingest", "retarget"]

    assert runner.run_stage("ingest", demo, out_root=out, config=config()).status == "cached"
    assert runner.run_stage("retarget", demo, out_root=out, config=config()).status == "cached"
    assert calls == ["ingest", "retarget"]

    # a retarget parameter changes only retarget's digest
    assert runner.run_stage("ingest", demo, out_root=out, config=config("retarget.explode=false")).status == "cached"
    # an ingest parameter re-runs ingest, whose new output then invalidates retarget
    assert runner.run_stage("ingest", demo, out_root=out, config=config("ingest.scale=2")).status == "ran"
    assert runner.run_stage("retarget", demo, out_root=out, config=config("ingest.scale=2")).status == "ran"
    assert calls == ["ingest", "retarget", "ingest", "retarget"]


def test_raw_input_change_and_force_rerun(setup):
    demo, out, calls, config = setup
    runner.run_stage("ingest", demo, out_root=out, config=config())
    (demo / "xsens.mvnx").write_text("<mvnx version='4'/>")
    assert runner.run_stage("ingest", demo, out_root=out, config=config()).status == "ran"
    assert runner.run_stage("ingest", demo, out_root=out, config=config(), force=True).status == "ran"
    assert calls == ["ingest"] * 3


def test_robot_stages_live_under_the_robot_scene_and_never_overwrite(setup):
    demo, out, calls, config = setup
    runner.run_stage("ingest", demo, out_root=out, config=config())
    a = runner.run_stage("retarget", demo, out_root=out, config=config())
    b = runner.run_stage("retarget", demo, out_root=out, config=config(), obstacle_height=0.31)
    assert a.stage_dir == out / "robot_h0.250" / "retarget"
    assert b.stage_dir == out / "robot_h0.310" / "retarget"
    assert pd.read_parquet(a.stage_dir / "coman_joints.parquet")["h"].iloc[0] == pytest.approx(0.25)
    assert pd.read_parquet(b.stage_dir / "coman_joints.parquet")["h"].iloc[0] == pytest.approx(0.31)
    # one ingest result serves both robot scenes
    assert calls.count("ingest") == 1


def test_manifest_and_parquet_metadata(setup):
    demo, out, calls, config = setup
    outcome = runner.run_stage("ingest", demo, out_root=out, config=config())
    manifest = read_manifest(outcome.stage_dir)
    assert manifest["status"] == "ok" and manifest["stage"] == "ingest"
    assert set(manifest["inputs"]) == {"raw/scene.yaml", "raw/xsens.mvnx"}
    assert manifest["inputs"]["raw/xsens.mvnx"] == sha256_file(demo / "xsens.mvnx")
    path = outcome.stage_dir / "xsens_segments.parquet"
    assert manifest["outputs"] == {"xsens_segments.parquet": sha256_file(path)}
    meta = parquet_metadata(path)
    assert meta["stage"] == "ingest" and meta["demo"] == "demo1"
    assert meta["provenance"] == manifest["inputs"]
    assert "wall_s" in manifest["timings"]
    umask = os.umask(0)
    os.umask(umask)
    for written in (path, outcome.stage_dir / "manifest.json"):  # ordinary files, readable as the umask allows
        assert stat.S_IMODE(written.stat().st_mode) == 0o666 & ~umask, written


def test_failed_stage_leaves_previous_artifacts_byte_identical(setup):
    demo, out, calls, config = setup
    runner.run_stage("ingest", demo, out_root=out, config=config())
    good = runner.run_stage("retarget", demo, out_root=out, config=config())
    before = {p.name: p.read_bytes() for p in good.stage_dir.iterdir()}
    with pytest.raises(RuntimeError):
        runner.run_stage("retarget", demo, out_root=out, config=config("retarget.explode=true"))
    after = {p.name: p.read_bytes() for p in good.stage_dir.iterdir()}
    assert after == before
    assert [p.name for p in good.stage_dir.parent.iterdir() if p.is_dir()] == ["retarget"]  # no temporary folder left


def test_missing_upstream_names_the_stage_to_run_first(setup):
    demo, out, calls, config = setup
    with pytest.raises(UpstreamMissing, match="run 'mcplan stage ingest' first"):
        runner.run_stage("retarget", demo, out_root=out, config=config())


def test_missing_required_raw_file_is_named(setup):
    demo, out, calls, config = setup
    (demo / "xsens.mvnx").unlink()
    with pytest.raises(InputError, match="xsens.mvnx"):
        runner.run_stage("ingest", demo, out_root=out, config=config())
    assert not (out / "ingest").exists()


def test_stage_folder_has_ordinary_permissions(setup):
    import os
    import stat

    demo, out, calls, config = setup
    outcome = runner.run_stage("ingest", demo, out_root=out, config=config())
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(outcome.stage_dir.stat().st_mode) == 0o777 & ~mask
