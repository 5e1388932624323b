"""What a module runs: its import closure inside the project, and the data files that code names.

A stage's code version is the digest of these files, so editing any module a
stage imports (directly or not, at module level or inside a function) re-runs
that stage, and editing any other module does not.  Both sets are computed
from the source with ``ast``, never listed by hand:

* modules: every ``import x`` / ``from x import y`` / ``from . import y`` whose
  target is a module of PROJECT_PACKAGES, followed recursively, with the
  ``__init__.py`` of every enclosing package (Python runs it on import);
* data files: a module's data files are the files its module-level path
  constants name, e.g. ``URDF_PATH = MODEL_DIR / "coman.urdf"`` with
  ``MODEL_DIR = Path(__file__).resolve().parent / "coman"``, or
  ``PROJECT_ROOT / "models" / "coman" / "contacts.yaml"`` with PROJECT_ROOT
  imported from mcplan.config.  The code that loads a file names it next to
  the loading code, so the declaration cannot drift from the read.  Files
  under config/ are parameters: their effective values are digested per
  config section (PARAM_SECTIONS), not as files.

Parsing is cached per process: the closure of a module is computed once.  Across
processes, ``code_files`` keeps its answers in ``.cache/code_files.json`` under
the project folder, keyed on the digest of every Python source of
PROJECT_PACKAGES (names and bytes): editing, adding or removing any source
recomputes them, and an up-to-date ``mcplan run`` parses nothing.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

PROJECT_PACKAGES = ("mcplan", "stages", "schemas", "models", "flows")
PARAMETER_FOLDER = "config"
CACHE_FILE = Path(".cache") / "code_files.json"   # under the project folder (git-ignored)


def module_path(root: Path, name: str) -> Path | None:
    """The source file of project module ``name`` under ``root`` (a package's __init__.py), if any."""
    if name.split(".")[0] not in PROJECT_PACKAGES:
        return None
    base = Path(root, *name.split("."))
    for path in (base / "__init__.py", base.with_suffix(".py")):
        if path.is_file():
            return path
    return None


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


@functools.lru_cache(maxsize=None)
def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_bytes(), filename=str(path))


def _statements(body):
    """Every statement in ``body`` and the blocks nested in it (imports are statements: expressions are skipped)."""
    for node in body:
        yield node
        for block in ("body", "orelse", "finalbody", "handlers", "cases"):
            yield from _statements(getattr(node, block, ()))


def _absolute(node: ast.ImportFrom, name: str, path: Path) -> str:
    if not node.level:
        return node.module or ""
    package = name.split(".") if _is_package(path) else name.split(".")[:-1]
    base = package[: len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _with_packages(dotted: str) -> list[str]:
    """``a.b.c`` -> a, a.b, a.b.c: importing a module runs the __init__ of every package around it."""
    parts = dotted.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


@functools.lru_cache(maxsize=None)
def direct_imports(root: Path, name: str) -> frozenset[str]:
    """The project modules that module ``name`` imports anywhere in its source, and its enclosing packages."""
    path = module_path(root, name)
    found = set(_with_packages(name))
    for node in _statements(_parse(path).body):
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.update(_with_packages(alias.name))
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, name, path)
            found.update(_with_packages(base))
            found.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import submodule`
    return frozenset(m for m in found if m != name and module_path(root, m) is not None)


@functools.lru_cache(maxsize=None)
def import_closure(root: Path, name: str) -> frozenset[str]:
    """Module ``name`` and every project module it imports, transitively."""
    seen, todo = {name}, [name]
    while todo:
        for imported in direct_imports(root, todo.pop()):
            if imported not in seen:
                seen.add(imported)
                todo.append(imported)
    return frozenset(seen)


def _evaluate(node: ast.expr, names: dict, path: Path):
    """The value of a path expression built from __file__, Path(), .resolve(), .parent(s), / and str (else None)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (str, int)):
        return node.value
    if isinstance(node, ast.Name):
        return path if node.id == "__file__" else names.get(node.id)
    if isinstance(node, ast.Call) and not node.keywords:
        if isinstance(node.func, ast.Name) and node.func.id == "Path" and len(node.args) == 1:
            value = _evaluate(node.args[0], names, path)
            return Path(value) if isinstance(value, (str, Path)) else None
        if isinstance(node.func, ast.Attribute) and node.func.attr == "resolve" and not node.args:
            return _evaluate(node.func.value, names, path)
        return None
    if isinstance(node, ast.Attribute) and node.attr == "parent":
        value = _evaluate(node.value, names, path)
        return value.parent if isinstance(value, Path) else None
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) and node.value.attr == "parents":
        value, index = _evaluate(node.value.value, names, path), _evaluate(node.slice, names, path)
        return value.parents[index] if isinstance(value, Path) and isinstance(index, int) else None
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
        left, right = _evaluate(node.left, names, path), _evaluate(node.right, names, path)
        return left / right if isinstance(left, Path) and isinstance(right, (str, Path)) else None
    return None


@functools.lru_cache(maxsize=None)
def path_constants(root: Path, name: str, importing: frozenset = frozenset()) -> dict[str, Path]:
    """The module-level names of module ``name`` bound to a path (its own, or imported from a project module).

    ``importing``: the modules whose constants are being computed (an import cycle is not followed).
    """
    path = module_path(root, name)
    names: dict = {}
    for node in _parse(path).body:
        if isinstance(node, ast.ImportFrom):
            source = _absolute(node, name, path)
            if module_path(root, source) is not None and source != name and source not in importing:
                constants = path_constants(root, source, importing | {name})
                names.update({alias.asname or alias.name: constants[alias.name]
                              for alias in node.names if alias.name in constants})
        elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            value = _evaluate(node.value, names, path)
            for target in targets:
                if isinstance(target, ast.Name):
                    names[target.id] = value
    return {key: value for key, value in names.items() if isinstance(value, Path)}


def _data_file_candidates(root: Path, name: str) -> set[Path]:
    """The paths module ``name``'s path constants name inside the project, other than source and parameters."""
    parameters = root / PARAMETER_FOLDER
    return {p for p in path_constants(root, name).values()
            if p.suffix != ".py" and root in p.parents and parameters not in p.parents}


def data_files(root: Path, name: str) -> frozenset[Path]:
    """The project files, other than Python source and parameters, that module ``name``'s path constants name."""
    return frozenset(p for p in _data_file_candidates(Path(root), name) if p.is_file())


def source_tree_digest(root: Path) -> str:
    """sha256 over the relative name and bytes of every Python source of PROJECT_PACKAGES under ``root``."""
    h = hashlib.sha256()
    for package in PROJECT_PACKAGES:
        for path in sorted(Path(root, package).rglob("*.py")):
            if "__pycache__" not in path.parts:
                h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _computed_code_files(root: Path, modules) -> dict[str, list[str]]:
    closure = set().union(*(import_closure(root, m) for m in modules))
    data = set().union(*(_data_file_candidates(root, m) for m in closure))
    return {"sources": sorted(str(module_path(root, m).relative_to(root)) for m in closure),
            "data": sorted(str(p.relative_to(root)) for p in data)}


def _read_cache(path: Path, tree: str) -> dict:
    try:
        cached = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return cached.get("entries", {}) if cached.get("source_tree") == tree else {}


def _write_cache(path: Path, tree: str, entries: dict) -> None:
    """Atomically, and only as a convenience: a read-only project folder just recomputes next time."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"source_tree": tree, "entries": entries}, f, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass


def code_files(root: Path, modules) -> list[Path]:
    """Sorted source and data files of ``modules`` and everything they import."""
    root = Path(root)
    key = ",".join(sorted(modules))
    tree = source_tree_digest(root)
    cache = root / CACHE_FILE
    entries = _read_cache(cache, tree)
    if key not in entries:
        entries[key] = _computed_code_files(root, modules)
        _write_cache(cache, tree, entries)
    entry = entries[key]
    data = (root / p for p in entry["data"])
    return sorted([root / p for p in entry["sources"]] + [p for p in data if p.is_file()])


def code_digest(root: Path, modules, salt: str = "") -> str:
    """sha256 over the project-relative name and bytes of every file in ``code_files(root, modules)``."""
    root = Path(root)
    h = hashlib.sha256(salt.encode())
    for path in code_files(root, modules):
        h.update(str(path.relative_to(root)).encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()
