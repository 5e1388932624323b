"""One line per headline number, for bench/run.py's closing table.

A benchmark prints its own table and, for each number worth a row in the summary, calls
``row(what, measured, target)``: a tab-separated line starting with ``SUMMARY`` that bench/run.py
collects (and leaves out of the echoed output).
"""

from __future__ import annotations

PREFIX = "SUMMARY\t"


def row(what: str, measured: str, target: str = "") -> None:
    print(f"{PREFIX}{what}\t{measured}\t{target}", flush=True)


def parse(line: str) -> tuple[str, str, str] | None:
    if not line.startswith(PREFIX):
        return None
    parts = line.rstrip("\n").split("\t")[1:] + ["", ""]
    return parts[0], parts[1], parts[2]
