"""The one error type a user can cause. The CLI turns it into one line and exit status 2."""

from __future__ import annotations


class McplanError(Exception):
    """A problem with the user's input, config or request (never a bug).

    Construct with the cause and, where known, where it is: a file, a line or
    frame in it, or the stage.  ``str()`` gives the one-line message the CLI
    prints.
    """

    def __init__(self, cause: str, *, file=None, line: int | None = None,
                 frame: int | None = None, stage: str | None = None):
        self.cause = cause
        self.file = None if file is None else str(file)
        self.line = line
        self.frame = frame
        self.stage = stage
        super().__init__(self.message())

    def message(self) -> str:
        where = []
        if self.stage:
            where.append(f"stage {self.stage}")
        if self.file:
            loc = self.file
            if self.line is not None:
                loc += f":{self.line}"
            where.append(loc)
        if self.frame is not None:
            where.append(f"frame {self.frame}")
        prefix = ", ".join(where)
        return f"{prefix}: {self.cause}" if prefix else self.cause


class InputError(McplanError):
    """A raw input file (MVNX, Motive CSV, scene.yaml, tags.csv) is malformed."""


class ConfigError(McplanError):
    """A bad config file or --set override."""


class StageError(McplanError):
    """A stage cannot do its job on valid input (e.g. an unreachable contact)."""


class UpstreamMissing(McplanError):
    """A stage was asked to run before the stages it reads from."""
