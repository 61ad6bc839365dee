"""Writing result folders all at once: nothing partial is left behind.

Files are written to a temporary folder beside the target and moved in
only when every one of them has been written.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

from ..errors import InvpendError
from ..plotting.renderer import render

Writer = Callable[[Path], object]


def _reason(v: float) -> str:
    kind = "NaN" if math.isnan(v) else ("+infinity" if v > 0 else "-infinity")
    return f"not a finite number ({kind}; JSON has none): the computation overflowed or is undefined"


def strict(data):
    """``data`` with every non-finite number replaced by null and the reason beside it.

    A non-finite value under key ``k`` becomes ``k: null`` plus ``k_note``; a list holding
    non-finite entries gets the note under its own key (``k_note``).  numpy scalars and
    arrays become plain numbers and lists.

    Parameters
    ----------
    data : object
        Nested dicts, lists, numbers, strings, numpy values.

    Returns
    -------
    object
        The JSON-safe copy.
    """
    value, _ = _strict(data)
    return value


def _strict(v):
    """(JSON-safe value, reason or None)."""
    if hasattr(v, "tolist") and not isinstance(v, str):  # numpy scalars and arrays
        v = v.tolist()
    if isinstance(v, bool) or v is None or isinstance(v, str | int):
        return v, None
    if isinstance(v, float):
        return (v, None) if math.isfinite(v) else (None, _reason(v))
    if isinstance(v, dict):
        out = {}
        for k, item in v.items():
            clean, why = _strict(item)
            out[k] = clean
            if why is not None and f"{k}_note" not in v:
                out[f"{k}_note"] = why
        return out, None
    if isinstance(v, list | tuple):
        pairs = [_strict(item) for item in v]
        reasons = [why for _, why in pairs if why is not None]
        why = None
        if reasons:
            why = "null entries: " + reasons[0] if len(set(reasons)) == 1 else "null entries are not finite numbers"
        return [clean for clean, _ in pairs], why
    return v, None


def dumps(data) -> str:
    """Strict JSON (what any parser accepts: no NaN or Infinity), indented, with a final newline.

    Parameters
    ----------
    data : object
        What to write (see :func:`strict`).

    Returns
    -------
    str
        The JSON text.
    """
    return json.dumps(strict(data), indent=2, allow_nan=False) + "\n"


def json_writer(data) -> Writer:
    """A writer of ``data`` as strict JSON (:func:`dumps`).

    Parameters
    ----------
    data : object
        What to write.

    Returns
    -------
    callable
        ``write(path)`` for :func:`write_all`.
    """

    def write(path: Path) -> None:
        path.write_text(dumps(data), encoding="utf-8")

    return write


def text_writer(text: str) -> Writer:
    """A writer of a UTF-8 text file.

    Parameters
    ----------
    text : str
        The file's content.

    Returns
    -------
    callable
        ``write(path)`` for :func:`write_all`.
    """

    def write(path: Path) -> None:
        path.write_text(text, encoding="utf-8")

    return write


def figure_writer(make_figure: Callable[[], object], dpi: int = 110, tight: bool = False) -> Writer:
    """Writes the figure (``tight`` crops to the drawn content), in the format its file name says.

    Drawn and saved as :func:`invpend.plotting.renderer.render` does it, so that a figure is the
    same file whichever command writes it (``invpend diagram`` and ``invpend simulate``'s
    ``diagram.png``).

    Parameters
    ----------
    make_figure : callable
        Returns a matplotlib ``Figure``; called only when the file is written.
    dpi : int
        Resolution of raster formats [1/inch].
    tight : bool
        Crop to the drawn content.

    Returns
    -------
    callable
        ``write(path)`` for :func:`write_all`.
    """

    def write(path: Path) -> None:
        fmt = Path(path).suffix.lstrip(".").lower() or "png"
        Path(path).write_bytes(render(make_figure, [(fmt, tight)], dpi)[0])

    return write


def default_folder(name: str) -> Path:
    """A command's default result folder for ``name``: ``out/<name>`` (one folder per scenario,
    beside ``out/sweep``, ``out/report`` and what ``invpend reproduce`` writes into ``out``).

    Parameters
    ----------
    name : str
        A scenario's name; characters other than letters, digits, ``.``, ``_`` and ``-`` become ``-``.

    Returns
    -------
    pathlib.Path
        ``out/<name>``.
    """
    import re

    safe = re.sub(r"[^\w.-]+", "-", name).strip(".-") or "scenario"
    return Path("out") / safe


def check_folder(out: Path) -> None:
    """Fail now, before any computing, if ``out`` cannot become a result folder.

    Parameters
    ----------
    out : pathlib.Path
        The folder to be.

    Raises
    ------
    InvpendError
        If it exists as a file, or a folder on its way is a file.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvpendError(f"--out {str(out)!r} exists and is not a folder")
    _check_parents(out)


def write_all(out: Path, writers: Mapping[str, Writer]) -> list[Path]:
    """Write ``writers`` (file name -> writer) into ``out`` atomically per folder.

    Parameters
    ----------
    out : pathlib.Path
        The result folder (created; files of the same names replaced).
    writers : mapping of str to callable
        File name to ``write(path)``.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    InvpendError
        If the folder cannot be written (nothing is left behind).
    """
    out = Path(out)
    check_folder(out)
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
    """Write one text file atomically (temporary file, then rename).

    Parameters
    ----------
    path : pathlib.Path
        The file.
    text : str
        Its content (UTF-8).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    if path.is_dir():
        raise InvpendError(f"--out {str(path)!r} is a folder, expected a file name")
    _check_parents(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise InvpendError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600: give the file the mode open() would
        with open(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        Path(tmp).replace(path)
    except OSError as exc:
        raise InvpendError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check_parents(path: Path) -> None:
    """A folder on the way to ``path`` that is a file is named as such (not "File exists")."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InvpendError(f"cannot write {str(path)!r}: {str(parent)!r} is a file, not a folder")
            return
