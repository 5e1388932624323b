"""Prefect's settings for this project, applied before Prefect is imported.

PREFECT_HOME (its SQLite database, logs, results) lives inside the project,
never in the user's home; analytics stay off (the machines are offline).
"""

from __future__ import annotations

import os
import sys

from mcplan.config import PROJECT_ROOT


def configure_prefect_env(quiet: bool | None = None) -> None:
    os.environ.setdefault("PREFECT_HOME", str(PROJECT_ROOT / ".prefect"))
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_UI_ENABLED", "false")
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
    if quiet is None:
        quiet = bool(os.environ.get("CI")) or not sys.stderr.isatty()
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING" if quiet else "INFO")
    # Dask's scheduler and nannies log every worker start and stop: only warnings, please.
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
