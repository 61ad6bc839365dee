"""Writing result folders all at once: nothing partial is left behind.

Files are written to a temporary folder beside the target and moved in
only when every one of them has been written.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

from ..errors import InvpendError

Writer = Callable[[Path], object]


def json_writer(data) -> Writer:
    def write(path: Path) -> None:
        path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")

    return write


def text_writer(text: str) -> Writer:
    def write(path: Path) -> None:
        path.write_text(text, encoding="utf-8")

    return write


def figure_writer(make_figure: Callable[[], object], dpi: int = 110, tight: bool = False) -> Writer:
    """Writes the figure (``tight`` crops to the drawn content: one more draw)."""

    def write(path: Path) -> None:
        make_figure().savefig(path, dpi=dpi, bbox_inches="tight" if tight else None)

    return write


def write_all(out: Path, writers: Mapping[str, Writer]) -> list[Path]:
    """Write ``writers`` (file name -> writer) into ``out`` atomically per folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvpendError(f"--out {str(out)!r} exists and is not a folder")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    except OSError as exc:
        raise InvpendError(f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    try:
        for name, write in writers.items():
            write(tmp / name)
        out.mkdir(exist_ok=True)
        written = []
        for name in writers:
            target = out / name
            if target.is_dir():
                shutil.rmtree(target)
            (tmp / name).replace(target)
            written.append(target)
        return written
    except OSError as exc:
        raise InvpendError(f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_file(path: Path, text: str) -> Path:
    """Write one text file atomically (temporary file, then rename)."""
    path = Path(path)
    if path.is_dir():
        raise InvpendError(f"--out {str(path)!r} is a folder, expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise InvpendError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    try:
        with open(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        Path(tmp).replace(path)
    except OSError as exc:
        raise InvpendError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path
