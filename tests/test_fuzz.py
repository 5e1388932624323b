"""Property-based fuzzing of both readers: whatever the bytes, only the project's own error escapes.

Seeds are real exports (../shared/realdata) and the committed sample demo;
mutations are random truncations, byte flips, deletions, insertions and
duplicated lines.  The example count is small here (make test); bench runs
it longer with MCPLAN_FUZZ_EXAMPLES.
"""

from __future__ import annotations

import os
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcplan.errors import McplanError
from stages.ingest.motive import read_motive_csv
from stages.ingest.mvnx import read_mvnx

ROOT = Path(__file__).resolve().parents[1]
REALDATA = ROOT.parent / "shared" / "realdata"
SAMPLE = ROOT / "data" / "raw" / "table_climb_small"
EXAMPLES = int(os.environ.get("MCPLAN_FUZZ_EXAMPLES", "40"))


def _seed(path: Path, max_bytes: int) -> bytes | None:
    """A seed file, cut to a whole number of lines of at most max_bytes (keeps each example fast)."""
    if not path.is_file():
        return None
    data = path.read_bytes()
    if len(data) > max_bytes:
        data = data[: data.rindex(b"\n", 0, max_bytes) + 1]
    return data


MVNX_SEEDS = [s for s in (_seed(REALDATA / "mvnx" / "blender-mvnx-io_test_mocap.mvnx", 200_000),
                          _seed(SAMPLE / "xsens.mvnx", 120_000)) if s]
CSV_SEEDS = [s for s in (_seed(REALDATA / "optitrack" / "hmv-s16_sample_optitrack_take.csv", 60_000),
                         _seed(REALDATA / "optitrack" / "ha5dzs_test_default.csv", 20_000),
                         _seed(SAMPLE / "optitrack.csv", 60_000)) if s]


@st.composite
def mutated(draw, seeds):
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "flip", "delete", "insert", "duplicate_line"]))
        if not data:
            break
        at = draw(st.integers(0, len(data) - 1))
        if kind == "truncate":
            del data[at:]
        elif kind == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 64))]
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        else:
            start = data.rfind(b"\n", 0, at) + 1
            end = data.find(b"\n", at)
            end = len(data) if end < 0 else end + 1
            data[end:end] = data[start:end]
    return bytes(data)


FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])


def _only_our_error(reader, path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        reader(path)
    except McplanError as exc:
        assert str(path) in str(exc)  # the one-line message names the file


@FUZZ
@given(data=st.data())
def test_mvnx_reader_raises_only_its_own_error(tmp_path, data):
    _only_our_error(read_mvnx, tmp_path / "fuzz.mvnx", data.draw(mutated(MVNX_SEEDS)))


@FUZZ
@given(data=st.data())
def test_motive_reader_raises_only_its_own_error(tmp_path, data):
    _only_our_error(read_motive_csv, tmp_path / "fuzz.csv", data.draw(mutated(CSV_SEEDS)))
