"""What the report's pictures cost: every contact stage rendered offscreen, on a sample climb.

    .venv/bin/python bench/bench_report.py [--demo table_climb] [--out DIR] [--screenshot PNG]

The demo is planned first (the pipeline up to validate, cached in data/processed or --out when up to date).
Each row times one kind of picture from scratch (a fresh GL context and model each); the last two rows
time the whole report with no cached pictures and with them. ``--screenshot PNG`` also loads the report in
headless Chromium and writes the top of the page, scaled to 900 pixels wide (the README's picture).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import pandas as pd  # noqa: E402

from bench.summary import row as summary_row  # noqa: E402
from mcplan import pictures, render  # noqa: E402
from mcplan.config import load_config  # noqa: E402
from mcplan.report import PICTURE_CACHE, demonstration_pictures, find_stage_dirs, write_report  # noqa: E402
from models import build_mujoco_scene  # noqa: E402
from schemas import postures as P  # noqa: E402
from schemas import validate as V  # noqa: E402
from stages.runner import available_stages, run_stage  # noqa: E402

TARGET_S = 10.0  # the filmstrip of the sample climb


def planned(demo: str, out: Path | None) -> Path:
    for stage in available_stages():
        outcome = run_stage(stage, ROOT / "data" / "raw" / demo, out_root=out)
    return outcome.stage_dir.parents[1]


def timed(what, function):
    started = time.perf_counter()
    result = function()
    return what, time.perf_counter() - started, result


def screenshot(report: Path, png: Path) -> None:
    from PIL import Image

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("--screenshot needs chromium (make system installs it)")
    with tempfile.TemporaryDirectory() as tmp:
        shot = Path(tmp) / "page.png"
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                        f"--user-data-dir={tmp}/profile", "--virtual-time-budget=8000", "--hide-scrollbars",
                        "--window-size=1400,1500", f"--screenshot={shot}", report.as_uri()],
                       check=True, capture_output=True, timeout=180)
        image = Image.open(shot).convert("RGB")
        image = image.resize((900, round(image.height * 900 / image.width)), Image.LANCZOS)
        png.parent.mkdir(parents=True, exist_ok=True)
        image.save(png, optimize=True)
    print(f"screenshot: {png} ({png.stat().st_size // 1024} KB)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", default="table_climb")
    parser.add_argument("--out", type=Path, help="output folder of the demo (default data/processed/DEMO)")
    parser.add_argument("--screenshot", type=Path, metavar="PNG")
    args = parser.parse_args(argv)
    out = planned(args.demo, args.out)
    params = load_config()["report"]
    stages = find_stage_dirs(out)
    postures_dir, validate_dir = stages["postures"][0], stages["validate"][0]
    postures = pd.read_parquet(postures_dir / P.POSTURES)
    sim = pd.read_parquet(validate_dir / V.SIM)
    validation = json.loads((validate_dir / V.VALIDATION).read_text())
    views = render.views(params)
    width, height = (int(v) for v in params["image_size"])
    obstacle = json.loads((postures_dir / "manifest.json").read_text())["params"]["robot_scene"]["obstacle"]["size"]

    def with_renderer(draw):
        scene = build_mujoco_scene(obstacle_size=tuple(obstacle))
        with render.Renderer(render.robot_model(scene), width, height) as renderer:
            return draw(renderer, scene)

    rows = [
        timed(f"plan: {len(postures)} stage postures x {len(views)} views",
              lambda: with_renderer(lambda r, s: pictures.plan_pictures(r, s, postures, views, params))),
        timed(f"physics: {len(validation['contact_stages'])} mid-holds x {len(views)} views",
              lambda: with_renderer(lambda r, s: pictures.sim_pictures(r, s, sim, validation, views, params))),
        timed(f"preview: {params['preview_frames']} frames",
              lambda: pictures.preview(build_mujoco_scene(obstacle_size=tuple(obstacle)), sim, params)),
    ]
    demo_dir = ROOT / "data" / "raw" / args.demo
    rows.append(timed("demonstration: stick figures",
                      lambda: demonstration_pictures(stages, demo_dir, postures, views, params)))
    shutil.rmtree(out / PICTURE_CACHE, ignore_errors=True)
    rows.append(timed("whole report, pictures drawn", lambda: write_report(out)))
    rows.append(timed("whole report, pictures cached", lambda: write_report(out)))
    print(f"report pictures, demo {args.demo} ({width} x {height} pixels)")
    for what, seconds, _ in rows:
        print(f"  {what:<44} {seconds:7.2f} s")
    filmstrip = sum(seconds for what, seconds, _ in rows[:2]) + rows[3][1]
    print(f"  {'filmstrip (plan + physics + demonstration)':<44} {filmstrip:7.2f} s   (target <= {TARGET_S:.0f} s)")
    summary_row("report: filmstrip of the sample climb", f"{filmstrip:.1f} s", f"<= {TARGET_S:.0f} s")
    if args.screenshot:
        screenshot(out / "report.html", args.screenshot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
