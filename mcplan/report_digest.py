"""Whether a demo's report.html is current: a digest of everything the page is drawn from.

Kept apart from mcplan.report (which imports matplotlib and MuJoCo) so that an up-to-date `mcplan run` can
tell in milliseconds that the page it would write is the one already there.
"""

from __future__ import annotations

import re
from pathlib import Path

from mcplan.artifacts import MANIFEST, read_manifest, sha256_file
from mcplan.code_version import code_digest
from mcplan.config import PROJECT_ROOT, digest

META = "mcplan-report"  # <meta name=META content=digest> in the page's head
DEMO_FILES = ("scene.yaml", "truth/stages.csv")  # read by the report from the demo folder


def report_digest(out_dir: Path, params: dict) -> str:
    """Digest of the stage manifests below ``out_dir`` (inputs, outputs, parameters, code, status), the demo
    files the report reads, the report's parameters and the code that draws it."""
    out_dir = Path(out_dir)
    manifests, demo_dirs = {}, set()
    for path in sorted(out_dir.rglob(MANIFEST)):
        manifest = read_manifest(path.parent) or {}
        manifests[str(path.parent.relative_to(out_dir))] = {
            k: manifest.get(k) for k in ("inputs", "outputs", "params_digest", "code_version", "status")}
        if manifest.get("demo_dir"):
            demo_dirs.add(manifest["demo_dir"])
    demo = {f"{d}/{name}": sha256_file(Path(d) / name) for d in sorted(demo_dirs) for name in DEMO_FILES
            if (Path(d) / name).is_file()}
    code = code_digest(PROJECT_ROOT, ["mcplan.report"])
    return digest({"manifests": manifests, "demo": demo, "params": params, "code": code})


def meta_tag(key: str) -> str:
    return f'<meta name="{META}" content="{key}">'


def is_current(page: Path, key: str) -> bool:
    """The page exists and was drawn from what ``key`` digests."""
    try:
        with open(page, encoding="utf-8", errors="replace") as fh:
            head = fh.read(4096)
    except FileNotFoundError:
        return False
    found = re.search(rf'<meta name="{META}" content="([0-9a-f]+)">', head)
    return bool(found) and found.group(1) == key
