"""Atomic output: a file is either fully written or not there at all."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


_UMASK = os.umask(0)
os.umask(_UMASK)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes files private; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    write_bytes_atomic(path, (json.dumps(data, indent=2) + "\n").encode("utf-8"))


def read_json(path: str | Path, error: type[Exception]) -> Any:
    """Parse a JSON file; a missing, unreadable or malformed file raises ``error`` with one clear line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None


def one_line(exc: BaseException) -> str:
    """An exception as one short line: its message's first line, or its type where it has none."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


@contextmanager
def optional_output(path: str | Path, warnings: list[str]) -> Iterator[None]:
    """Write an output the result does not depend on (a picture, a drawing, a replay) inside this block:
    if that fails, remove whatever it left at ``path``, add one line "NAME not written: REASON" to
    ``warnings`` and carry on, so one broken picture never costs the structure. Required outputs are
    written outside such a block and still fail the command."""
    path = Path(path)
    try:
        yield
    except Exception as exc:  # any failure of an optional output; Ctrl-C still stops the command
        path.unlink(missing_ok=True)
        warnings.append(f"{path.name} not written: {one_line(exc)}")


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging folder; on success move its files into ``out_dir``, on any error leave nothing.

    Files are moved one by one with ``os.replace`` (atomic per file), so an existing ``out_dir`` keeps its
    other contents and never holds a half-written file.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".stackitup-", dir=out_dir))
    try:
        yield stage
        for item in sorted(stage.iterdir()):
            os.replace(item, out_dir / item.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
