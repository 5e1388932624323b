"""Run one stage: resolve its inputs, skip it when nothing changed, write its artifacts atomically.

A stage is a module ``stages.<name>`` exposing

    CONSUMES        upstream stage -> the files of it that it reads, e.g. {"ingest": (XSENS_SEGMENTS,)};
                    only these files' digests are its inputs (visualisations feed nothing), and
                    ctx.upstream_file refuses any other
    RAW_INPUTS      files of the demo folder it needs, e.g. ("scene.yaml",)
    OPTIONAL_INPUTS files of the demo folder it reads when present, e.g. ("tags.csv",)
    PARAM_SECTIONS  config sections it reads, its own first, e.g. ("postures", "model")
    run(ctx) -> dict    writes its artifacts into ctx.out_dir, returns a JSON-able summary

Its code version is computed, not listed: the digest of the import closure
of ``stages.<name>`` and of this runner inside the project, with the data
files that code names (mcplan/code_version.py).

One run at a time writes a stage folder: the cache check, the clean-up of a
killed run's leftovers, the run and the swap happen under the folder's lock
(mcplan.artifacts.folder_lock), so a second run waits and then finds the
stage current, or with ``wait=False`` fails naming the holder.

It imports no Prefect: flows/ wraps ``run_stage`` as one task per stage.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcplan import __version__
from mcplan.artifacts import (MANIFEST, atomic_directory, clean_leftovers, folder_lock, read_manifest, sha256_file,
                              write_json_atomic, write_parquet)
from mcplan.code_version import code_digest, code_files
from mcplan.config import PROJECT_ROOT, digest, load_config
from mcplan.errors import InputError, UpstreamMissing
from schemas import SCHEMA_VERSION
from stages.scene import load_scene, robot_scene_name

STAGE_ORDER = ("ingest", "contacts", "retarget", "postures", "transitions", "validate")
# Stages from retarget on depend on the robot scene and live under robot_h<height>/.
RECORDING_STAGES = ("ingest", "contacts")


@dataclass
class StageContext:
    name: str
    demo: str
    demo_dir: Path
    out_dir: Path                      # temporary folder: write artifacts here
    params: dict                       # this stage's own config section
    config: dict                       # the whole effective config (read other sections via PARAM_SECTIONS)
    scene: dict
    upstream_dirs: dict[str, Path]     # stage name -> its final artifact folder (read through upstream_file)
    consumes: dict[str, tuple] = field(default_factory=dict)   # the stage's CONSUMES
    input_digests: dict[str, str] = field(default_factory=dict)

    def raw(self, filename: str) -> Path | None:
        path = self.demo_dir / filename
        return path if path.is_file() else None

    def upstream_path(self, stage: str, filename: str) -> Path:
        """Where upstream artifact ``filename`` of ``stage`` is (it may be absent); refused unless declared."""
        if filename not in self.consumes.get(stage, ()):
            raise UndeclaredInput(f"stage '{self.name}' reads {stage}/{filename} but its CONSUMES does not list it "
                                  f"(stages/{self.name}/__init__.py); declare it so the file is part of its cache key")
        return self.upstream_dirs[stage] / filename

    def upstream_file(self, stage: str, filename: str) -> Path:
        path = self.upstream_path(stage, filename)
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


class UndeclaredInput(RuntimeError):
    """A stage read an upstream file it does not declare in CONSUMES: a bug in the stage, not a user error."""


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


def _code_modules(name: str) -> tuple[str, str]:
    """The modules whose import closure stage ``name`` runs: its package and this runner."""
    if name not in STAGE_ORDER:
        raise InputError(f"unknown stage '{name}' (stages: {', '.join(STAGE_ORDER)})")
    return __name__, f"stages.{name}"


def stage_code_files(name: str, root: Path = PROJECT_ROOT) -> list[Path]:
    """The source and data files of stage ``name``'s code (mcplan/code_version.py), under project folder ``root``."""
    return code_files(Path(root), _code_modules(name))


def code_version(name: str, root: Path = PROJECT_ROOT) -> str:
    """Digest of stage_code_files(name, root)."""
    return code_digest(Path(root), _code_modules(name), salt=__version__)


def consumed(module) -> dict[str, tuple]:
    """The stage's CONSUMES: upstream stage -> the files of it the stage reads."""
    return dict(getattr(module, "CONSUMES", {}))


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
        outputs = manifest.get("outputs", {})
        for filename in (f for f in consumed(module)[up_name] if f in outputs):  # an absent optional file: no key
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


@dataclass
class _StageRun:
    """What a stage run of ``name`` is decided on: its folder, upstream folders, parameters and code."""
    name: str
    module: object
    demo_dir: Path
    scene: dict
    final_dir: Path
    upstream: dict[str, Path]
    params: dict
    params_digest: str
    code: str

    @classmethod
    def prepare(cls, name: str, demo_dir, out_root, config: dict, obstacle_height: float | None) -> "_StageRun":
        module = stage_module(name)
        demo_dir = Path(demo_dir)
        if not demo_dir.is_dir():
            raise InputError("demo folder not found", file=demo_dir)
        scene = load_scene(demo_dir / "scene.yaml", obstacle_height=obstacle_height)
        out_root = Path(out_root) if out_root else default_out_root(demo_dir)
        params = _params(module, config, scene, name)
        return cls(name, module, demo_dir, scene, stage_dir(out_root, name, scene),
                   {up: stage_dir(out_root, up, scene) for up in consumed(module)}, params, digest(params),
                   code_version(name))

    def current(self) -> dict | None:
        """The folder's manifest when it is up to date with the inputs, parameters and code, else None."""
        inputs = _input_digests(self.module, self.demo_dir, self.upstream, self.name)
        previous = read_manifest(self.final_dir)
        return previous if _is_current(previous, inputs, self.params_digest, self.code, self.final_dir) else None


def stage_status(name: str, demo_dir, *, out_root=None, config: dict | None = None,
                 obstacle_height: float | None = None) -> StageOutcome | None:
    """The cached outcome of stage ``name`` when its folder is up to date, else None (it would run).

    Reads only: no lock is taken, so a folder another process is rewriting may read as out of date."""
    config = config if config is not None else load_config()
    stage = _StageRun.prepare(name, demo_dir, out_root, config, obstacle_height)
    try:
        previous = stage.current()
    except (InputError, UpstreamMissing):
        return None  # the run itself says what is missing
    return None if previous is None else StageOutcome(name, "cached", stage.final_dir, previous)


def run_stage(name: str, demo_dir, *, out_root=None, config: dict | None = None, config_file=None,
              sets=(), obstacle_height: float | None = None, force: bool = False, wait: bool = True) -> StageOutcome:
    """Run stage ``name`` on ``demo_dir`` (or reuse its artifacts when inputs, params and code are unchanged).

    ``wait``: when another process is writing the same stage folder, wait for it (then, usually, reuse what it
    wrote) rather than fail with FolderBusy.
    """
    config = config if config is not None else load_config(config_file, sets)
    stage = _StageRun.prepare(name, demo_dir, out_root, config, obstacle_height)
    final_dir = stage.final_dir
    with folder_lock(final_dir, wait=wait, stage=name):
        inputs = _input_digests(stage.module, stage.demo_dir, stage.upstream, name)
        clean_leftovers(final_dir)  # a killed earlier run may have left its temporary folder
        previous = read_manifest(final_dir)
        if not force and _is_current(previous, inputs, stage.params_digest, stage.code, final_dir):
            return StageOutcome(name, "cached", final_dir, previous)
        key = {"inputs": inputs, "params": stage.params, "params_digest": stage.params_digest,
               "code_version": stage.code}
        started, t0 = time.time(), time.perf_counter()
        with atomic_directory(final_dir) as tmp:
            ctx = StageContext(name=name, demo=stage.demo_dir.resolve().name, demo_dir=stage.demo_dir, out_dir=tmp,
                               params=config.get(name, {}), config=config, scene=stage.scene,
                               upstream_dirs=stage.upstream, consumes=consumed(stage.module), input_digests=inputs)
            summary = stage.module.run(ctx) or {}
            manifest = _manifest(ctx, key, summary, started, time.perf_counter() - t0)
            write_json_atomic(tmp / MANIFEST, manifest)
        return StageOutcome(name, "ran", final_dir, manifest)


def _manifest(ctx: StageContext, key: dict, summary: dict, started: float, wall_s: float) -> dict:
    """What a finished run wrote (digests of ctx.out_dir's files), from what (key) and how long it took."""
    return {
        "stage": ctx.name,
        "schema_version": SCHEMA_VERSION,
        "demo": ctx.demo,
        "demo_dir": str(ctx.demo_dir.resolve()),
        "robot_scene": None if ctx.name in RECORDING_STAGES else robot_scene_name(ctx.scene),
        **key,
        "outputs": {p.name: sha256_file(p) for p in sorted(ctx.out_dir.iterdir())
                    if p.is_file() and p.name != MANIFEST},
        "timings": {"started_unix_s": round(started, 3), "wall_s": round(wall_s, 4)},
        "status": "ok",
        "summary": summary,
    }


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
