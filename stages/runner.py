"""Run one stage: resolve its inputs, skip it when nothing changed, write its artifacts atomically.

A stage is a module ``stages.<name>`` exposing

    UPSTREAM        stages whose artifacts it reads, e.g. ("ingest",)
    RAW_INPUTS      files of the demo folder it needs, e.g. ("scene.yaml",)
    OPTIONAL_INPUTS files of the demo folder it reads when present, e.g. ("tags.csv",)
    PARAM_SECTIONS  config sections it reads, its own first, e.g. ("postures", "model")
    run(ctx) -> dict    writes its artifacts into ctx.out_dir, returns a JSON-able summary

It imports no Prefect: flows/ wraps ``run_stage`` as one task per stage.
"""

from __future__ import annotations

import hashlib
import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcplan import __version__
from mcplan.artifacts import (MANIFEST, atomic_directory, clean_leftovers, read_manifest, sha256_file,
                              write_json_atomic, write_parquet)
from mcplan.config import PROJECT_ROOT, digest, load_config
from mcplan.errors import InputError, UpstreamMissing
from schemas import SCHEMA_VERSION
from stages.scene import load_scene, robot_scene_name

STAGE_ORDER = ("ingest", "contacts", "retarget", "postures", "transitions", "validate")
# Stages from retarget on depend on the robot scene and live under robot_h<height>/.
RECORDING_STAGES = ("ingest", "contacts")
# Source folders whose content is part of every stage's code version.
SHARED_CODE = ("mcplan/artifacts.py", "mcplan/config.py", "stages/runner.py", "stages/scene.py", "schemas")


@dataclass
class StageContext:
    name: str
    demo: str
    demo_dir: Path
    out_dir: Path                      # temporary folder: write artifacts here
    params: dict                       # this stage's own config section
    config: dict                       # the whole effective config (read other sections via PARAM_SECTIONS)
    scene: dict
    upstream: dict[str, Path]          # stage name -> its final artifact folder
    input_digests: dict[str, str] = field(default_factory=dict)

    def raw(self, filename: str) -> Path | None:
        path = self.demo_dir / filename
        return path if path.is_file() else None

    def upstream_file(self, stage: str, filename: str) -> Path:
        path = self.upstream[stage] / filename
        if not path.is_file():
            raise UpstreamMissing(f"artifact {filename} of stage '{stage}' is missing; run "
                                  f"'mcplan stage {stage}' first", stage=self.name, file=path)
        return path

    def section(self, name: str) -> dict:
        return self.config.get(name, {})

    def metadata(self, **extra) -> dict:
        """Key-value metadata every artifact carries: schema version, stage, demo, provenance."""
        return {"schema_version": SCHEMA_VERSION, "stage": self.name, "demo": self.demo,
                "provenance": self.input_digests, **extra}

    def write_parquet(self, table, filename: str, **extra_metadata) -> Path:
        path = self.out_dir / filename
        write_parquet(table, path, metadata=self.metadata(**extra_metadata))
        return path


@dataclass
class StageOutcome:
    name: str
    status: str                        # "ran" or "cached"
    stage_dir: Path
    manifest: dict


def stage_module(name: str):
    if name not in STAGE_ORDER:
        raise InputError(f"unknown stage '{name}' (stages: {', '.join(STAGE_ORDER)})")
    return importlib.import_module(f"stages.{name}")


def default_out_root(demo_dir: Path) -> Path:
    return PROJECT_ROOT / "data" / "processed" / Path(demo_dir).resolve().name


def stage_dir(out_root: Path, name: str, scene: dict) -> Path:
    if name in RECORDING_STAGES:
        return Path(out_root) / name
    return Path(out_root) / robot_scene_name(scene) / name


def code_version(name: str) -> str:
    """Digest of the source this stage runs: its package, shared code, and the model files."""
    roots = [f"stages/{name}", *SHARED_CODE, *getattr(stage_module(name), "CODE_DEPS", ())]
    if name not in RECORDING_STAGES:
        roots.append("models")
    h = hashlib.sha256(__version__.encode())
    for root in sorted(set(roots)):
        base = PROJECT_ROOT / root
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*")
                                                      if p.is_file() and p.suffix in (".py", ".yaml", ".urdf", ".json"))
        for path in files:
            h.update(str(path.relative_to(PROJECT_ROOT)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _input_digests(module, demo_dir: Path, upstream: dict[str, Path], name: str) -> dict[str, str]:
    digests = {}
    for filename in getattr(module, "RAW_INPUTS", ()):
        path = demo_dir / filename
        if not path.is_file():
            raise InputError(f"required file {filename} is missing from the demo folder", file=path)
        digests[f"raw/{filename}"] = sha256_file(path)
    for filename in getattr(module, "OPTIONAL_INPUTS", ()):
        path = demo_dir / filename
        if path.is_file():
            digests[f"raw/{filename}"] = sha256_file(path)
    for up_name, up_dir in upstream.items():
        manifest = read_manifest(up_dir)
        if manifest is None or manifest.get("status") != "ok":
            raise UpstreamMissing(f"no artifacts of stage '{up_name}' at {up_dir}; run "
                                  f"'mcplan stage {up_name}' first", stage=name)
        for filename in manifest.get("outputs", {}):
            path = up_dir / filename
            if not path.is_file():
                raise UpstreamMissing(f"artifact {filename} of stage '{up_name}' is missing; run "
                                      f"'mcplan stage {up_name}' first", stage=name, file=path)
            digests[f"{up_name}/{filename}"] = sha256_file(path)
    return digests


def _params(module, config: dict, scene: dict, name: str) -> dict:
    sections = getattr(module, "PARAM_SECTIONS", (name,))
    params = {section: config.get(section, {}) for section in sections}
    if name not in RECORDING_STAGES:
        params["robot_scene"] = scene["robot"]  # overrides such as --obstacle-height
    return params


def _is_current(manifest: dict | None, inputs: dict, params_digest: str, code: str, folder: Path) -> bool:
    if not manifest or manifest.get("status") != "ok":
        return False
    if (manifest.get("inputs") != inputs or manifest.get("params_digest") != params_digest
            or manifest.get("code_version") != code):
        return False
    for filename, sha in manifest.get("outputs", {}).items():
        path = folder / filename
        if not path.is_file() or sha256_file(path) != sha:
            return False
    return True


def run_stage(name: str, demo_dir, *, out_root=None, config: dict | None = None, config_file=None,
              sets=(), obstacle_height: float | None = None, force: bool = False) -> StageOutcome:
    """Run stage ``name`` on ``demo_dir`` (or reuse its artifacts when inputs, params and code are unchanged)."""
    module = stage_module(name)
    demo_dir = Path(demo_dir)
    if not demo_dir.is_dir():
        raise InputError("demo folder not found", file=demo_dir)
    config = config if config is not None else load_config(config_file, sets)
    scene = load_scene(demo_dir / "scene.yaml", obstacle_height=obstacle_height)
    out_root = Path(out_root) if out_root else default_out_root(demo_dir)
    final_dir = stage_dir(out_root, name, scene)
    upstream = {up: stage_dir(out_root, up, scene) for up in getattr(module, "UPSTREAM", ())}

    inputs = _input_digests(module, demo_dir, upstream, name)
    params = _params(module, config, scene, name)
    params_digest = digest(params)
    code = code_version(name)
    clean_leftovers(final_dir)  # a killed earlier run may have left its temporary folder
    previous = read_manifest(final_dir)
    if not force and _is_current(previous, inputs, params_digest, code, final_dir):
        return StageOutcome(name, "cached", final_dir, previous)

    started = time.time()
    t0 = time.perf_counter()
    with atomic_directory(final_dir) as tmp:
        ctx = StageContext(name=name, demo=demo_dir.resolve().name, demo_dir=demo_dir, out_dir=tmp,
                           params=config.get(name, {}), config=config, scene=scene,
                           upstream=upstream, input_digests=inputs)
        summary = module.run(ctx) or {}
        outputs = {p.name: sha256_file(p) for p in sorted(tmp.iterdir()) if p.is_file() and p.name != MANIFEST}
        manifest = {
            "stage": name,
            "schema_version": SCHEMA_VERSION,
            "demo": ctx.demo,
            "demo_dir": str(demo_dir.resolve()),
            "robot_scene": None if name in RECORDING_STAGES else robot_scene_name(scene),
            "inputs": inputs,
            "params": params,
            "params_digest": params_digest,
            "code_version": code,
            "outputs": outputs,
            "timings": {"started_unix_s": round(started, 3), "wall_s": round(time.perf_counter() - t0, 4)},
            "status": "ok",
            "summary": summary,
        }
        write_json_atomic(tmp / MANIFEST, manifest)
    return StageOutcome(name, "ran", final_dir, manifest)


def available_stages() -> list[str]:
    """The stages of STAGE_ORDER that this build provides, in order (a prefix of the pipeline)."""
    found = []
    for name in STAGE_ORDER:
        try:
            module = importlib.import_module(f"stages.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stages.{name}":
                break
            raise
        if not hasattr(module, "run"):
            break
        found.append(name)
    return found
