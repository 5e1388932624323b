"""The sweep: many demos × many robot obstacle heights, scaled out over Dask worker processes.

Each demo's recording stages (ingest, contacts) run once; every obstacle
height then runs its own chain of robot stages on them (the thesis's
re-planning for new obstacle dimensions).  A failing chain (say, an obstacle
too high to climb) does not stop the others: its verdict is reported.
"""

from __future__ import annotations

from flows.env import configure_prefect_env

configure_prefect_env()

from pathlib import Path  # noqa: E402

from prefect import flow  # noqa: E402

from flows.pipeline import stage_task  # noqa: E402
from mcplan.config import load_config  # noqa: E402
from stages.runner import RECORDING_STAGES, available_stages, default_out_root  # noqa: E402


def _task_runner(workers: int, address: str | None):
    from prefect_dask import DaskTaskRunner

    if address:
        return DaskTaskRunner(address=address)
    return DaskTaskRunner(cluster_kwargs={"n_workers": workers, "threads_per_worker": 1, "processes": True,
                                          "dashboard_address": None})


def sweep(demo_dirs: list[str], heights: list[float], *, out_base: str | None = None, config_file=None,
          sets=(), workers: int = 2, dask_address: str | None = None, until: str | None = None) -> list[dict]:
    """Run the sweep flow with a Dask task runner; returns one row per (demo, height)."""
    runner = _task_runner(workers, dask_address)
    return sweep_flow.with_options(task_runner=runner)(
        demo_dirs=demo_dirs, heights=heights, out_base=out_base, config_file=config_file, sets=list(sets),
        until=until)


@flow(name="mcplan-sweep", log_prints=True)
def sweep_flow(demo_dirs: list[str], heights: list[float], out_base: str | None = None,
               config_file: str | None = None, sets: list[str] | None = None,
               until: str | None = None) -> list[dict]:
    config = load_config(config_file, sets or ())
    names = available_stages()
    if until:
        names = names[: names.index(until) + 1] if until in names else names
    recording = [n for n in names if n in RECORDING_STAGES]
    robot = [n for n in names if n not in RECORDING_STAGES]
    chains = []
    for demo in demo_dirs:
        out_root = str(Path(out_base) / Path(demo).name) if out_base else str(default_out_root(Path(demo)))
        upstream = None
        for name in recording:
            upstream = stage_task.submit(name, demo, out_root, config, None, wait_for=[upstream] if upstream else [])
        for height in heights:
            previous = upstream
            futures = []
            for name in robot:
                previous = stage_task.submit(name, demo, out_root, config, float(height),
                                             wait_for=[previous] if previous else [])
                futures.append(previous)
            chains.append((demo, height, upstream, futures))
    rows = []
    for demo, height, recording_future, futures in chains:
        row = {"demo": Path(demo).name, "height_m": float(height), "last_stage": None, "verdict": None, "error": None}
        for future in ([recording_future] if recording_future else []) + futures:
            state = future.wait() or future.state
            if not state.is_completed():
                row["error"] = _error_text(state)
                row["verdict"] = "error"
                break
            result = future.result()
            row["last_stage"] = result["name"]
            row["verdict"] = result["summary"].get("verdict", row["verdict"])
        rows.append(row)
    return rows


def _error_text(state) -> str:
    try:
        state.result()
    except Exception as exc:  # noqa: BLE001 - the reason of a failed chain, reported in the table
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return state.name or "failed"


def summary_table(rows: list[dict]) -> str:
    lines = [f"{'demo':<22} {'height m':>8}  {'verdict':<8} {'last stage':<12} note"]
    for r in rows:
        lines.append(f"{r['demo']:<22} {r['height_m']:>8.3f}  {r['verdict'] or '-':<8} {str(r['last_stage']):<12} "
                     f"{r['error'] or ''}")
    for demo in sorted({r["demo"] for r in rows}):
        mine = [r for r in rows if r["demo"] == demo]
        passing = [r["height_m"] for r in mine if r["verdict"] == "pass"]
        if passing:
            lines.append(f"{demo}: largest height that validates: {max(passing):.3f} m")
        elif any(r["last_stage"] == "validate" or r["verdict"] == "error" for r in mine):
            lines.append(f"{demo}: no height validates")
        else:
            lines.append(f"{demo}: not validated (the sweep stopped before the validate stage)")
    return "\n".join(lines)
