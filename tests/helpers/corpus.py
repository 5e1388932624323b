"""A corpus of bad inputs, generated from the committed sample demo (never hand-written blobs).

``short_demo(dst)`` writes a 4-second cut of data/raw/table_climb_small (the
real-format header, the first frames) so each case runs in a fraction of a
second; ``cases()`` lists the corruptions, each a function that damages one
file of a copy of that demo.  The corpus covers MVNX, Motive CSV, scene.yaml
and tags.csv: truncations at random offsets, bit flips, wrong counts, units,
NaN/inf, missing markers, duplicated frames, non-monotonic time, enormous
values, empty files and wrong encodings.
"""

from __future__ import annotations

import random
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "data" / "raw" / "table_climb_small"
SHORT_SECONDS = 4.0


def short_demo(dst: Path) -> Path:
    """A short demo in the sample's exact formats: the header and the first SHORT_SECONDS of frames."""
    dst.mkdir(parents=True, exist_ok=True)
    text = (SAMPLE / "xsens.mvnx").read_text()
    rate = float(re.search(r'frameRate="([\d.]+)"', text).group(1))
    last = int(SHORT_SECONDS * rate)
    cut = text.index(f'index="{last}"')
    cut = text.rindex("<frame ", 0, cut)
    tail = text[text.index("</frames>"):]
    (dst / "xsens.mvnx").write_text(text[:cut] + tail.lstrip("\t"))
    lines = (SAMPLE / "optitrack.csv").read_text().splitlines(keepends=True)
    header = next(i for i, line in enumerate(lines) if line.startswith("Frame,"))
    rows = lines[header + 1:]
    keep = [r for r in rows if float(r.split(",", 2)[1]) < SHORT_SECONDS + 1.5]
    (dst / "optitrack.csv").write_text("".join(lines[:header + 1] + keep))
    shutil.copy(SAMPLE / "scene.yaml", dst / "scene.yaml")
    return dst


@dataclass(frozen=True)
class Case:
    name: str
    file: str                     # the damaged file in the demo folder
    stage: str                    # the stage that reads it
    damage: Callable[[Path], None]
    expect: str | None            # a fragment of the one-line error; None: a documented recovery
    recovery: str = ""            # for a recovery: what the stage summary must record (key=value)


def _edit(name: str, fn: Callable[[str], str], encoding: str = "utf-8"):
    def damage(demo: Path) -> None:
        path = demo / name
        path.write_bytes(fn(path.read_text()).encode(encoding))
    return damage


def _bytes(name: str, fn: Callable[[bytes], bytes]):
    def damage(demo: Path) -> None:
        path = demo / name
        path.write_bytes(fn(path.read_bytes()))
    return damage


def _truncate_at(fraction_seed: int):
    def fn(data: bytes) -> bytes:
        rng = random.Random(fraction_seed)
        return data[: int(len(data) * rng.uniform(0.05, 0.95))]
    return fn


def _flip_bits_in_numbers(seed: int, count: int = 3):
    """Flip bits of digits inside frame data so that they stop being digits (e.g. '3' -> 's')."""
    def fn(data: bytes) -> bytes:
        rng = random.Random(seed)
        out = bytearray(data)
        start = data.index(b'type="normal"') if b'type="normal"' in data else data.index(b"\nFrame,") + 200
        digits = [i for i in range(start, len(data)) if 48 <= data[i] <= 57]
        for i in rng.sample(digits, count):
            out[i] ^= 0x40  # '0'-'9' -> 'p'-'y'
        return bytes(out)
    return fn


def _nth_frame_stream(text: str, stream: str, n: int) -> tuple[int, int]:
    """Span of the values of <stream> inside the n-th normal frame."""
    start = text.index(f'index="{n}"')
    a = text.index(f"<{stream}>", start) + len(stream) + 2
    return a, text.index(f"</{stream}>", a)


def _replace_value(stream: str, n: int, k: int, value: str):
    def fn(text: str) -> str:
        a, b = _nth_frame_stream(text, stream, n)
        values = text[a:b].split()
        values[k] = value
        return text[:a] + " ".join(values) + text[b:]
    return fn


def _drop_value(stream: str, n: int):
    def fn(text: str) -> str:
        a, b = _nth_frame_stream(text, stream, n)
        return text[:a] + " ".join(text[a:b].split()[:-1]) + text[b:]
    return fn


def _duplicate_frame(n: int):
    def fn(text: str) -> str:
        start = text.rindex("<frame ", 0, text.index(f'index="{n}"'))
        end = text.index("</frame>", start) + len("</frame>")
        return text[:end] + "\n" + text[start:end] + text[end:]
    return fn


def _swap_frames(n: int):
    def fn(text: str) -> str:
        a = text.rindex("<frame ", 0, text.index(f'index="{n}"'))
        mid = text.index("</frame>", a) + len("</frame>")
        b = text.index("<frame ", mid)
        end = text.index("</frame>", b) + len("</frame>")
        return text[:a] + text[b:end] + text[mid:b] + text[a:mid] + text[end:]
    return fn


def _csv_rows(fn_rows):
    def fn(text: str) -> str:
        lines = text.splitlines(keepends=True)
        header = next(i for i, line in enumerate(lines) if line.startswith("Frame,"))
        return "".join(lines[:header + 1] + fn_rows(lines[header + 1:]))
    return fn


def _csv_cell(row: int, col: int, value: str):
    def rows(data):
        cells = data[row].rstrip("\r\n").split(",")
        cells[col] = value
        data[row] = ",".join(cells) + "\n"
        return data
    return _csv_rows(rows)


def _csv_drop_marker(marker: str):
    """Remove one marker's three columns from every header and data row."""
    def fn(text: str) -> str:
        lines = text.splitlines(keepends=True)
        names = next(line for line in lines if line.startswith(",Name,")).rstrip("\r\n").split(",")
        drop = {i for i, name in enumerate(names) if name == marker}
        out = []
        for line in lines:
            if line.count(",") >= len(names) - 1:
                cells = line.rstrip("\r\n").split(",")
                line = ",".join(c for i, c in enumerate(cells) if i not in drop) + "\n"
            out.append(line)
        return "".join(out)
    return fn


def _yaml_edit(old: str, new: str):
    def fn(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    return fn


def _write(name: str, content: str):
    def damage(demo: Path) -> None:
        (demo / name).write_text(content)
    return damage


TAGS_HEADER = "t_start,t_end,link,state,surface\n"


def cases() -> list[Case]:
    mv, csv, scene, tags = "xsens.mvnx", "optitrack.csv", "scene.yaml", "tags.csv"
    out = [
        # --- MVNX ---
        Case("mvnx truncated (a)", mv, "ingest", _bytes(mv, _truncate_at(1)), "xsens.mvnx"),
        Case("mvnx truncated (b)", mv, "ingest", _bytes(mv, _truncate_at(2)), "xsens.mvnx"),
        Case("mvnx truncated (c)", mv, "ingest", _bytes(mv, _truncate_at(3)), "xsens.mvnx"),
        Case("mvnx bit flips", mv, "ingest", _bytes(mv, _flip_bits_in_numbers(4)), "xsens.mvnx"),
        Case("mvnx empty", mv, "ingest", _write(mv, ""), "xsens.mvnx"),
        Case("mvnx not xml", mv, "ingest", _bytes(mv, lambda d: b"Frame,Time\n0,0.0\n"), "xsens.mvnx"),
        Case("mvnx wrong root", mv, "ingest", _edit(mv, lambda t: t.replace("<mvnx ", "<bvh ", 1)
                                                    .replace("</mvnx>", "</bvh>")), "xsens.mvnx"),
        Case("mvnx segment count", mv, "ingest",
             _edit(mv, _yaml_edit('segmentCount="23"', 'segmentCount="22"')), "xsens.mvnx"),
        Case("mvnx non-numeric value", mv, "ingest", _edit(mv, _replace_value("position", 5, 3, "1.2.3")), "frame"),
        Case("mvnx value count", mv, "ingest", _edit(mv, _drop_value("orientation", 7)), "frame"),
        Case("mvnx NaN", mv, "ingest", _edit(mv, _replace_value("orientation", 9, 0, "nan")), "frame"),
        Case("mvnx inf", mv, "ingest", _edit(mv, _replace_value("position", 11, 2, "inf")), "frame"),
        Case("mvnx enormous position", mv, "ingest", _edit(mv, _replace_value("position", 13, 1, "3e+12")), "frame"),
        Case("mvnx duplicated frame", mv, "ingest", _edit(mv, _duplicate_frame(20)), "frame"),
        Case("mvnx non-monotonic frames", mv, "ingest", _edit(mv, _swap_frames(30)), "frame"),
        Case("mvnx utf-16", mv, "ingest", _edit(mv, lambda t: t, encoding="utf-16"), "xsens.mvnx"),
        Case("mvnx binary garbage", mv, "ingest",
             _bytes(mv, lambda d: bytes(random.Random(5).randrange(256) for _ in range(4096))), "xsens.mvnx"),
        Case("mvnx zero frame rate", mv, "ingest", _edit(mv, _yaml_edit('frameRate="60"', 'frameRate="0"')),
             "xsens.mvnx"),
        # --- Motive CSV ---
        Case("csv truncated mid-row", csv, "ingest", _bytes(csv, lambda d: d[: d.rindex(b",", 0, len(d) - 500)]),
             "optitrack.csv"),
        Case("csv truncated (random)", csv, "ingest", _bytes(csv, _truncate_at(6)), "optitrack.csv"),
        Case("csv header only", csv, "ingest", _edit(csv, lambda t: t[: t.index("\n", t.index("Frame,")) + 1]),
             "optitrack.csv"),
        Case("csv unknown unit", csv, "ingest", _edit(csv, _yaml_edit("Millimeters", "Furlongs")), "Furlongs"),
        Case("csv duplicate column key", csv, "ingest",
             _edit(csv, lambda t: t.replace(",RHeel,RHeel,RHeel,", ",LHeel,LHeel,LHeel,", 1)
                   .replace('"49CE9DBEB4C9AA25185E4AF092EEC788"', '"5A0A338BC362C7DDB6877A5F7F04FD0A"')),
             "optitrack.csv"),
        Case("csv NaN cell", csv, "ingest", _edit(csv, _csv_cell(10, 4, "nan")), "optitrack.csv"),
        Case("csv inf cell", csv, "ingest", _edit(csv, _csv_cell(12, 5, "-inf")), "optitrack.csv"),
        Case("csv non-numeric cell", csv, "ingest", _edit(csv, _csv_cell(14, 6, "12,5mm".replace(",", ";"))),
             "optitrack.csv"),
        Case("csv enormous value", csv, "ingest", _edit(csv, _csv_cell(16, 7, "4e15")), "optitrack.csv"),
        Case("csv duplicated frame", csv, "ingest", _edit(csv, _csv_rows(lambda r: r[:30] + [r[29]] + r[30:])),
             "optitrack.csv"),
        Case("csv non-monotonic frames", csv, "ingest",
             _edit(csv, _csv_rows(lambda r: r[:40] + [r[41], r[40]] + r[42:])), "optitrack.csv"),
        Case("csv missing table marker", csv, "ingest", _edit(csv, _csv_drop_marker("TableCorner")), "TableCorner"),
        Case("csv empty", csv, "ingest", _write(csv, ""), "optitrack.csv"),
        # A take name in a Windows code page: read as Latin-1, recorded in the summary.
        Case("csv latin-1 bytes", csv, "ingest", _bytes(csv, lambda d: d.replace(b"Take 20", b"Take M\xfcnchen 20", 1)),
             None, recovery="optitrack.encoding=latin-1"),
        Case("csv wrong row length", csv, "ingest", _edit(csv, _csv_rows(lambda r: r[:50] + [r[50].rstrip("\r\n")
                                                                                            + ",1.0\n"] + r[51:])),
             "optitrack.csv"),
        # --- scene.yaml ---
        Case("scene empty", scene, "ingest", _write(scene, ""), "scene.yaml"),
        Case("scene invalid yaml", scene, "ingest", _edit(scene, _yaml_edit("body_height: 1.6", "body_height: [1.6")),
             "scene.yaml"),
        Case("scene missing key", scene, "ingest", _edit(scene, _yaml_edit("  body_height: 1.6\n", "")),
             "human.body_height"),
        Case("scene negative size", scene, "ingest", _edit(scene, _yaml_edit("[0.8, 3.8, 0.55]", "[0.8, -3.8, 0.55]")),
             "human.obstacle.size"),
        Case("scene wrong type", scene, "ingest", _edit(scene, _yaml_edit("body_height: 1.6", "body_height: tall")),
             "body_height"),
        Case("scene unknown up axis", scene, "ingest", _edit(scene, _yaml_edit("up_axis: y", "up_axis: w")), "up"),
        # --- tags.csv (read by the contacts stage) ---
        Case("tags missing column", tags, "contacts", _write(tags, "t_start,t_end,link\n0.5,1.0,LHand\n"), "tags.csv"),
        Case("tags unknown link", tags, "contacts", _write(tags, TAGS_HEADER + "0.5,1.0,LPaw,on,obstacle_top\n"),
             "LPaw"),
        Case("tags end before start", tags, "contacts", _write(tags, TAGS_HEADER + "2.0,1.0,LHand,on,obstacle_top\n"),
             "tags.csv"),
        Case("tags non-numeric time", tags, "contacts", _write(tags, TAGS_HEADER + "soon,1.0,LHand,on,obstacle_top\n"),
             "tags.csv"),
        Case("tags unknown state", tags, "contacts", _write(tags, TAGS_HEADER + "0.5,1.0,LHand,maybe,obstacle_top\n"),
             "maybe"),
        Case("tags unknown surface", tags, "contacts", _write(tags, TAGS_HEADER + "0.5,1.0,LHand,on,ceiling\n"),
             "ceiling"),
        Case("tags utf-16", tags, "contacts",
             lambda demo: (demo / "tags.csv").write_bytes((TAGS_HEADER + "0.5,1.0,LHand,on,obstacle_top\n")
                                                          .encode("utf-16")), "tags.csv"),
    ]
    return out
