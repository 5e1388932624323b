"""Cache keys: a stage's code version covers exactly the project code it imports and the data files it loads,
and its inputs are exactly the upstream files it declares (CONSUMES)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from modulefinder import ModuleFinder
from pathlib import Path

import pytest

from mcplan.code_version import PROJECT_PACKAGES, import_closure
from mcplan.config import PROJECT_ROOT
from stages import runner
from stages.runner import STAGE_ORDER, StageContext, UndeclaredInput, code_version

ROBOT_STAGES = {"retarget", "postures", "transitions", "validate"}


def _project_modules_found_by_modulefinder(name: str) -> set[Path]:
    """An independent static answer: the stdlib's bytecode scanner, searching the project folder only."""
    finder = ModuleFinder(path=[str(PROJECT_ROOT)])
    finder.import_hook(name)
    return {Path(m.__file__).resolve() for m in finder.modules.values()
            if m.__file__ and PROJECT_ROOT in Path(m.__file__).resolve().parents}


def _stage_sources(name: str) -> set[Path]:
    return {p.resolve() for p in runner.stage_code_files(name) if p.suffix == ".py"}


@pytest.fixture(scope="module")
def modulefinder_closures() -> dict[str, set[Path]]:
    base = _project_modules_found_by_modulefinder("stages.runner")
    return {name: base | _project_modules_found_by_modulefinder(f"stages.{name}") for name in STAGE_ORDER}


@pytest.mark.parametrize("name", STAGE_ORDER)
def test_closure_equals_modulefinder_and_holds_every_module_python_loads(name, modulefinder_closures):
    assert _stage_sources(name) == modulefinder_closures[name]
    # what Python really loads on importing the stage (a fresh interpreter) is part of it too
    script = ("import json, sys, stages.runner, stages.%s; "
              "print(json.dumps([getattr(m, '__file__', None) for m in list(sys.modules.values())]))" % name)
    out = subprocess.run([sys.executable, "-c", script], cwd=PROJECT_ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(PROJECT_ROOT), "PATH": "/usr/bin:/bin"}, check=True).stdout
    package_dirs = [PROJECT_ROOT / package for package in PROJECT_PACKAGES]  # not a .venv inside the project
    loaded = {Path(f).resolve() for f in json.loads(out)
              if f and any(folder in Path(f).resolve().parents for folder in package_dirs)}
    assert loaded <= _stage_sources(name)
    assert len(loaded) >= 5


def test_known_imports_are_in_the_closure():
    validate = import_closure(PROJECT_ROOT, "stages.validate")
    assert {"stages.ik.qp", "stages.ik.kinematics", "mcplan.mcap_io", "mcplan.errors"} <= validate
    assert "stages.validate.video" in validate           # imported inside a function: still code it runs
    assert "stages.validate.handmade" not in validate    # a fixture nobody imports is not
    assert "mcplan.progress" in import_closure(PROJECT_ROOT, "stages.postures")
    assert not any(m.startswith("models") for m in import_closure(PROJECT_ROOT, "stages.contacts"))


@pytest.fixture(scope="module")
def project_copy(tmp_path_factory) -> Path:
    """The project's code, models and config copied: the tests edit a file there and put it back."""
    root = tmp_path_factory.mktemp("project")
    for folder in (*PROJECT_PACKAGES, "config"):
        shutil.copytree(PROJECT_ROOT / folder, root / folder, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _stages_changed_by(root: Path, path: Path, before: dict[str, str]) -> set[str]:
    original = path.read_bytes()
    try:
        path.write_bytes(original + b"\n# edited\n")
        return {name for name in STAGE_ORDER if code_version(name, root) != before[name]}
    finally:
        path.write_bytes(original)


def test_editing_a_module_reruns_exactly_the_stages_that_import_it(project_copy, modulefinder_closures):
    root = project_copy
    before = {name: code_version(name, root) for name in STAGE_ORDER}
    assert len(set(before.values())) == len(STAGE_ORDER)
    modules = sorted(p for folder in PROJECT_PACKAGES for p in (root / folder).rglob("*.py"))
    assert len(modules) > 80
    for path in modules:
        original = PROJECT_ROOT / path.relative_to(root)
        expected = {name for name, files in modulefinder_closures.items() if original in files}
        assert _stages_changed_by(root, path, before) == expected, path.relative_to(root)
    assert {name: code_version(name, root) for name in STAGE_ORDER} == before


@pytest.mark.parametrize("data_file, stages", [
    ("models/coman/coman.urdf", ROBOT_STAGES),
    ("models/coman/contacts.yaml", {"contacts"} | ROBOT_STAGES),   # priorities.py and models/robot.py read it
    ("models/xsens_to_coman.yaml", {"retarget"}),
    ("models/coman/README.md", set()),
    ("config/defaults.yaml", set()),   # parameters count per section, through the params digest
])
def test_editing_a_data_file_reruns_the_stages_whose_code_loads_it(project_copy, data_file, stages):
    root = project_copy
    before = {name: code_version(name, root) for name in STAGE_ORDER}
    assert _stages_changed_by(root, root / data_file, before) == stages


def test_a_stage_may_read_only_the_upstream_files_it_declares(tmp_path):
    (tmp_path / "contacts").mkdir()
    (tmp_path / "contacts" / "contact_stages.parquet").write_bytes(b"x")
    ctx = StageContext(name="postures", demo="d", demo_dir=tmp_path, out_dir=tmp_path, params={}, config={},
                       scene={}, upstream_dirs={"contacts": tmp_path / "contacts"},
                       consumes={"contacts": ("contact_stages.parquet",)})
    assert ctx.upstream_file("contacts", "contact_stages.parquet") == tmp_path / "contacts" / "contact_stages.parquet"
    with pytest.raises(UndeclaredInput, match=r"reads contacts/contacts.mcap but its CONSUMES does not list it"):
        ctx.upstream_file("contacts", "contacts.mcap")


@pytest.mark.parametrize("name", STAGE_ORDER)
def test_declared_inputs_are_upstream_data_never_visualisations(name):
    consumes = runner.consumed(runner.stage_module(name))
    assert all(STAGE_ORDER.index(up) < STAGE_ORDER.index(name) for up in consumes)
    files = [f for files in consumes.values() for f in files]
    assert all(f.endswith(".parquet") for f in files), files
    assert (name == "ingest") == (not files)


def test_code_files_cache_follows_every_source_edit(tmp_path):
    """The cross-process cache of code_files (.cache/code_files.json) answers as a fresh computation, and an
    edited, added or removed source makes it recompute."""
    from mcplan import code_version as cv

    def write(rel, text):
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)

    write("stages/__init__.py", "")
    write("stages/a.py", "import stages.b\n")
    write("stages/b.py", "X = 1\n")
    write("stages/c.py", "from pathlib import Path\nDATA = Path(__file__).resolve().parent / 'c.yaml'\n")
    write("stages/c.yaml", "k: 1\n")

    def files():
        for cached in (cv.direct_imports, cv.import_closure, cv.path_constants, cv._parse):
            cached.cache_clear()   # a new process: only the file cache remains
        return [str(p.relative_to(tmp_path)) for p in cv.code_files(tmp_path, ["stages.a"])]

    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py"]
    assert (tmp_path / cv.CACHE_FILE).is_file()
    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py"]   # from the cache
    write("stages/b.py", "import stages.c\n")
    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py", "stages/c.py", "stages/c.yaml"]
    (tmp_path / "stages/c.yaml").unlink()                                      # a data file gone: not listed
    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py", "stages/c.py"]
    write("stages/b.py", "from stages import d\n")                           # a module that does not exist yet
    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py"]
    write("stages/d.py", "")
    assert files() == ["stages/__init__.py", "stages/a.py", "stages/b.py", "stages/d.py"]
