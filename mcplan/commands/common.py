"""Options shared by the commands that run stages."""

from __future__ import annotations

import argparse


def add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR",
                        help="output folder for this demo (default: data/processed/<demo>)")
    parser.add_argument("--obstacle-height", type=float, metavar="H",
                        help="robot obstacle height in m (overrides robot.obstacle.size[2] of scene.yaml)")
    parser.add_argument("--config", metavar="FILE", help="YAML file overriding config/defaults.yaml")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="STAGE.KEY=VALUE",
                        help="override one parameter (repeatable)")
    parser.add_argument("--no-wait", dest="wait", action="store_false",
                        help="when another run is writing a stage folder, exit (status 2) naming it instead of waiting")
    parser.add_argument("--video", dest="sets", action="append_const", const="validate.video=true",
                        help="validate also renders the simulated run into sim.mp4 (offscreen, EGL or OSMesa)")
