"""The Prefect flow: one demo through every stage, each stage one task.

Stages are plain functions (stages.runner.run_stage); this module only
orchestrates them.  Caching is the runner's: a stage whose inputs, params and
code digests match its manifest is skipped, across runs and processes (Prefect's
own cache policy is keyed on the run, so it is switched off here).
"""

from __future__ import annotations

from flows.env import configure_prefect_env

configure_prefect_env()

import logging  # noqa: E402
from pathlib import Path  # noqa: E402

from prefect import flow, get_run_logger, task  # noqa: E402
from prefect.artifacts import create_markdown_artifact  # noqa: E402
from prefect.cache_policies import NO_CACHE  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from mcplan.errors import McplanError  # noqa: E402
from stages.runner import available_stages, default_out_root, run_stage  # noqa: E402


_USER_ERRORS = ("McplanError", "InputError", "ConfigError", "StageError", "UpstreamMissing", "FolderBusy")


class _UserErrorFilter(logging.Filter):
    """A user's error is reported once, by the CLI, as one line: Prefect's copies of it (with tracebacks) are dropped.

    Bugs (any other exception) keep Prefect's full logging.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, McplanError):
            return False
        message = record.getMessage()
        return not any(f"{name}(" in message or f"{name}:" in message for name in _USER_ERRORS)


def _quiet_user_errors() -> None:
    user_filter = _UserErrorFilter()
    for name in ("prefect", "prefect.flow_runs", "prefect.task_runs", ""):
        for handler in logging.getLogger(name).handlers:
            if not any(isinstance(f, _UserErrorFilter) for f in handler.filters):
                handler.addFilter(user_filter)


def _retry_transient(task_, task_run, state) -> bool:
    """Retry only what may pass on a second try (I/O hiccups, a locked database), never bad input."""
    try:
        state.result()
    except McplanError:
        return False
    except Exception:  # noqa: BLE001 - anything else may be transient
        return True
    return False


@task(cache_policy=NO_CACHE, retries=2, retry_delay_seconds=1, retry_condition_fn=_retry_transient,
      task_run_name="{name}")
def stage_task(name: str, demo_dir: str, out_root: str, config: dict, obstacle_height: float | None,
               force: bool = False, wait: bool = True) -> dict:
    outcome = run_stage(name, demo_dir, out_root=out_root, config=config,
                        obstacle_height=obstacle_height, force=force, wait=wait)
    _publish(outcome)
    return {"name": name, "status": outcome.status, "dir": str(outcome.stage_dir),
            "summary": outcome.manifest.get("summary", {}),
            "wall_s": outcome.manifest.get("timings", {}).get("wall_s")}


def _publish(outcome) -> None:
    manifest = outcome.manifest
    lines = [f"## {outcome.name} ({outcome.status})", "", f"Folder: `{outcome.stage_dir}`", "",
             "| artifact | sha256 |", "|---|---|"]
    lines += [f"| `{name}` | `{sha[:16]}` |" for name, sha in sorted(manifest.get("outputs", {}).items())]
    summary = manifest.get("summary") or {}
    if summary:
        lines += ["", "| summary | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in sorted(summary.items()) if not isinstance(v, (dict, list))]
    key = f"{manifest.get('demo', 'demo')}-{outcome.name}".lower().replace("_", "-")
    create_markdown_artifact(markdown="\n".join(lines), key=key, description=f"{outcome.name} artifacts")


@flow(name="mcplan-demo", log_prints=True)
def demo_flow(demo_dir: str, out_root: str | None = None, config_file: str | None = None,
              sets: list[str] | None = None, obstacle_height: float | None = None,
              stages: list[str] | None = None, force: bool = False, wait: bool = True) -> list[dict]:
    """Run ``demo_dir`` through ``stages`` (default: every available stage, in order).

    ``wait``: a stage folder another process is writing is waited for (else FolderBusy, exit 2).
    """
    _quiet_user_errors()
    config = load_config(config_file, sets or ())
    out_root = out_root or str(default_out_root(Path(demo_dir)))
    logger = get_run_logger()
    results = []
    for name in stages or available_stages():
        result = stage_task(name, demo_dir, out_root, config, obstacle_height, force, wait)
        logger.info("%s: %s", name, result["status"])
        results.append(result)
    return results


if __name__ == "__main__":  # a deployment for users with a Prefect server: `python -m flows.pipeline`
    demo_flow.serve(name="mcplan-demo")
