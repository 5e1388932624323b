"""The `mcplan` command line.

Each sub-command lives in its own module exposing ``configure(parser)`` and
``run(args) -> int``; they are imported lazily so that `mcplan --help` stays
fast and a broken optional dependency cannot break unrelated commands.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from mcplan.errors import McplanError

# name -> (module, one-line help)
COMMANDS = {
    "run": ("mcplan.commands.run", "run a demo through every stage (Prefect flow)"),
    "stage": ("mcplan.commands.stage", "run one stage on existing upstream artifacts"),
    "ingest": ("mcplan.commands.ingest", "convert MVNX / BVH / Motive CSV files to Parquet (+ MCAP)"),
    "inspect": ("mcplan.commands.inspect", "summarise an artifact, a stage folder or a raw file"),
    "report": ("mcplan.commands.report", "write an HTML report for a processed demo"),
    "synth": ("mcplan.synth.cli", "generate a synthetic climbing demonstration"),
    "sweep": ("mcplan.commands.sweep", "plan a batch of demos over obstacle heights"),
    "model": ("mcplan.commands.model", "load COMAN in Pinocchio and MuJoCo and print a summary"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mcplan",
        description="Turn a human climbing demonstration into a validated COMAN multi-contact plan.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module_name)
        module = _load(module_name)
        if module is not None:
            module.configure(p)
    return parser


def _load(module_name: str):
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return None  # command not available in this build
        raise


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    module = _load(args._module)
    if module is None:
        print(f"mcplan: the '{args.command}' command is not available yet", file=sys.stderr)
        return 2
    try:
        return int(module.run(args) or 0)
    except McplanError as exc:
        print(f"mcplan: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mcplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
