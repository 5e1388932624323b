"""`mcplan run DEMO_DIR`: the whole pipeline as a Prefect flow (embedded server by default)."""

from __future__ import annotations

from pathlib import Path

from mcplan.commands.common import add_run_options


def configure(parser) -> None:
    parser.add_argument("demo_dir", metavar="DEMO_DIR", help="folder with xsens.mvnx (or xsens.bvh / demo.bvh) / optitrack.csv / scene.yaml")
    parser.add_argument("--force", action="store_true", help="re-run every stage even when up to date")
    parser.add_argument("--until", metavar="STAGE", help="stop after this stage (default: run every stage)")
    add_run_options(parser)


def run(args) -> int:
    from mcplan.artifacts import MANIFEST
    from mcplan.config import load_config
    from mcplan.errors import ConfigError, McplanError
    from stages.runner import available_stages, default_out_root, stage_status

    stages = available_stages()
    if args.until:
        if args.until not in stages:
            raise ConfigError(f"--until: no stage '{args.until}' (stages: {', '.join(stages)})")
        stages = stages[: stages.index(args.until) + 1]
    out_root = Path(args.out) if args.out else default_out_root(Path(args.demo_dir))
    config = load_config(args.config, args.sets or ())
    cached = [] if args.force else [stage_status(name, args.demo_dir, out_root=out_root, config=config,
                                                 obstacle_height=args.obstacle_height) for name in stages]
    if cached and all(cached):  # nothing to do: no flow, no Prefect server
        return _finish([{"name": c.name, "status": c.status, "dir": str(c.stage_dir),
                         "summary": c.manifest.get("summary", {})} for c in cached], out_root, config)

    from flows.pipeline import demo_flow  # imports Prefect: only when something runs
    from flows.server import start_embedded_server
    from mcplan.report import write_report

    start_embedded_server()
    try:
        results = demo_flow(demo_dir=args.demo_dir, out_root=args.out, config_file=args.config, sets=args.sets,
                            obstacle_height=args.obstacle_height, stages=stages, force=args.force, wait=args.wait)
    except McplanError:
        if any(out_root.rglob(MANIFEST)):  # the user still gets the report of what was made
            print(f"report of the stages that ran: {write_report(out_root, params=config['report'])}")
        raise
    return _finish(results, out_root, config)


def _finish(results: list[dict], out_root: Path, config: dict) -> int:
    """The stage table, the report and the verdict; exit status 1 for a plan that fails validation."""
    from mcplan.report_digest import is_current, report_digest

    print(f"{'stage':<12} {'status':<7} {'wall s':>8}  folder")
    for r in results:
        wall = "" if r["status"] == "cached" else f"{r['wall_s']:.2f}"
        print(f"{r['name']:<12} {r['status']:<7} {wall:>8}  {r['dir']}")
    page = out_root / "report.html"
    if not is_current(page, report_digest(out_root, config["report"])):
        from mcplan.report import write_report  # matplotlib and MuJoCo: only when the page changes
        write_report(out_root, page, config["report"])
    print(f"report: {page}")
    summary = next((r["summary"] for r in results if r["name"] == "validate"), None) or {}
    verdict = summary.get("verdict")
    if verdict:
        failed = summary.get("failed") or []
        print(f"verdict: {verdict}" + (f" ({', '.join(failed)})" if failed else ""))
        return 0 if verdict == "pass" else 1
    return 0
