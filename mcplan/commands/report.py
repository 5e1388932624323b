"""`mcplan report OUT_DEMO_DIR`: one self-contained HTML page with the demo's figures and verdict."""

from __future__ import annotations

from pathlib import Path


def configure(parser) -> None:
    parser.add_argument("out_dir", metavar="OUT_DEMO_DIR", help="a demo output folder, e.g. data/processed/table_climb")
    parser.add_argument("--html", metavar="FILE", help="where to write the page (default: OUT_DEMO_DIR/report.html)")


def run(args) -> int:
    from mcplan.errors import InputError
    from mcplan.report import write_report

    if not Path(args.out_dir).is_dir():
        raise InputError("no such folder", file=args.out_dir)
    path = write_report(Path(args.out_dir), args.html)
    print(f"report: {path}")
    return 0
