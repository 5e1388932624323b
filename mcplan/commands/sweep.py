"""`mcplan sweep DEMO_DIR... --obstacle-heights 0.20,0.25,...`: batch planning over obstacle sizes with Dask."""

from __future__ import annotations

from mcplan.errors import ConfigError


def configure(parser) -> None:
    parser.add_argument("demo_dirs", nargs="+", metavar="DEMO_DIR")
    parser.add_argument("--obstacle-heights", required=True, metavar="H,H,...",
                        help="robot obstacle heights in m, comma-separated")
    parser.add_argument("--out", metavar="DIR", help="base output folder (default: data/processed)")
    parser.add_argument("--workers", type=int, default=2, help="local Dask worker processes (default 2)")
    parser.add_argument("--dask-address", metavar="ADDR", help="use an existing Dask cluster instead")
    parser.add_argument("--until", metavar="STAGE", help="stop after this stage (default: run every stage)")
    parser.add_argument("--config", metavar="FILE")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="STAGE.KEY=VALUE")


def parse_heights(text: str) -> list[float]:
    try:
        heights = [float(h) for h in text.split(",") if h.strip()]
    except ValueError:
        raise ConfigError(f"--obstacle-heights expects numbers separated by commas, got '{text}'") from None
    if not heights or any(h <= 0 for h in heights):
        raise ConfigError(f"--obstacle-heights must be positive, got '{text}'")
    return heights


def run(args) -> int:
    heights = parse_heights(args.obstacle_heights)
    if args.workers < 1:
        raise ConfigError("--workers must be at least 1")
    from flows.server import prefect_server
    from flows.sweep import summary_table, sweep

    with prefect_server():
        rows = sweep(args.demo_dirs, heights, out_base=args.out, config_file=args.config, sets=args.sets,
                     workers=args.workers, dask_address=args.dask_address, until=args.until)
    print(summary_table(rows))
    return 0
