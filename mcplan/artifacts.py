"""Artifact files: content digests, atomic stage folders, manifests, Parquet with metadata.

A stage writes into a fresh temporary folder beside its final one; only when
every file is complete is the folder swapped into place, so a failed or killed
stage leaves the previous good artifacts untouched and never a half-written file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from filelock import FileLock, Timeout

from mcplan.errors import McplanError
from mcplan.numbers import canonical_floats

MANIFEST = "manifest.json"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write a single file atomically (temp file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_umask())  # mkstemp makes it private; an artifact is an ordinary file
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_json_atomic(path: Path, obj) -> None:
    """JSON text with every float at fixed precision (mcplan.numbers), so the bytes do not depend on the machine."""
    text = json.dumps(canonical_floats(obj), indent=2, sort_keys=True, default=str)
    write_bytes_atomic(path, (text + "\n").encode())


@contextlib.contextmanager
def atomic_directory(final: Path):
    """Yield a temporary folder; on success it replaces ``final`` in one rename.

    The old folder is moved aside first and deleted only after the new one is
    in place, so at every instant ``final`` is either the old complete folder
    or the new complete one (a crash between the two renames leaves the old one
    under ``.<name>.old-*``, which the next run cleans up).
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(final)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; a stage folder is an ordinary folder
    try:
        yield tmp
        _fsync_tree(tmp)
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
            old.rmdir()
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def clean_leftovers(final: Path) -> None:
    """Remove what a killed run left beside ``final`` (or restore its old folder, see atomic_directory)."""
    for leftover in final.parent.glob(f".{final.name}.*-*"):
        if leftover.name.startswith(f".{final.name}.old-") and not final.exists():
            os.replace(leftover, final)  # a crash between the two renames: restore the old folder
        else:
            shutil.rmtree(leftover, ignore_errors=True)


def _fsync_tree(folder: Path) -> None:
    for path in folder.rglob("*"):
        if path.is_file():
            with open(path, "rb") as fh:
                os.fsync(fh.fileno())


class FolderBusy(McplanError):
    """Another process holds the lock of the folder this run would write (and the user asked not to wait)."""


def lock_paths(final: Path) -> tuple[Path, Path]:
    """The lock file of folder ``final`` and the file naming its holder: beside the folder, which is swapped whole."""
    final = Path(final)
    return final.parent / f".{final.name}.lock", final.parent / f".{final.name}.lock.holder"


def lock_holder(final: Path) -> str:
    """Who holds the lock of ``final``, as one phrase (pid, host, command, since when)."""
    try:
        h = json.loads(lock_paths(final)[1].read_text())
        return f"pid {h['pid']} on {h['host']} ({h['command']}) since {h['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


def acquire_saying(lock: FileLock, notice_after_s: float, waiting) -> None:
    """Acquire ``lock``, blocking; when it has not come within ``notice_after_s``, write ``waiting()`` on stderr."""
    try:
        lock.acquire(timeout=notice_after_s)
    except Timeout:
        # written, not print()ed: inside a Prefect task print goes to the run logger, which hides INFO when quiet
        sys.stderr.write(waiting() + "\n")
        sys.stderr.flush()
        lock.acquire()


@contextlib.contextmanager
def folder_lock(final: Path, *, wait: bool = True, notice_after_s: float = 2.0, stage: str | None = None):
    """Hold the lock of folder ``final`` for the block: one writer per folder across processes.

    Contended: with ``wait`` the call blocks, saying on stderr after ``notice_after_s``
    who holds the lock; without, it raises FolderBusy naming the holder.  The lock
    is the OS's (flock), so a killed holder releases it.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    lock_file, holder_file = lock_paths(final)
    lock = FileLock(lock_file)
    if wait:
        acquire_saying(lock, notice_after_s, lambda: f"waiting for {final}: it is being written by {lock_holder(final)}")
    else:
        try:
            lock.acquire(timeout=0)
        except Timeout:
            raise FolderBusy(f"{final} is being written by {lock_holder(final)}; "
                             "wait for it or run again without --no-wait", stage=stage) from None
    try:
        write_json_atomic(holder_file, {"pid": os.getpid(), "host": socket.gethostname(),
                                        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
                                        "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            holder_file.unlink()
        lock.release()


def read_manifest(stage_dir: Path) -> dict | None:
    path = Path(stage_dir) / MANIFEST
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def write_parquet(table, path: Path, *, metadata: dict) -> None:
    """Write a table (pyarrow.Table or pandas.DataFrame) with key-value metadata, deterministically.

    ``metadata`` values are stored as JSON strings under ``mcplan.<key>``.
    """
    if not isinstance(table, pa.Table):
        table = pa.Table.from_pandas(table, preserve_index=False)
    existing = dict(table.schema.metadata or {})
    existing.pop(b"pandas", None)  # pandas' own block embeds library versions: not content
    for key, value in metadata.items():
        existing[f"mcplan.{key}".encode()] = json.dumps(value, sort_keys=True, default=str).encode()
    table = table.replace_schema_metadata(existing)
    pq.write_table(table, path, compression="zstd", write_statistics=True)


def parquet_metadata(path: Path) -> dict:
    """The ``mcplan.*`` key-value metadata of a Parquet file, decoded."""
    meta = pq.read_schema(path).metadata or {}
    out = {}
    for key, value in meta.items():
        k = key.decode()
        if k.startswith("mcplan."):
            out[k[len("mcplan."):]] = json.loads(value.decode())
    return out
