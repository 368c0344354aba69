"""Writing results: atomic files and the one conversion to JSON.

Every output file is written through :func:`atomic_path`: a temp file in the target
folder, then ``os.replace``, so a reader (or an interrupted run) sees either the old
file or the complete new one, never a partial file; a failed write leaves no temp file
behind. Every record that goes into JSON passes :func:`to_jsonable`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def _default_file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


# mkstemp creates 0600 files; outputs get the mode a plain open() would give them
FILE_MODE = _default_file_mode()


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temp path beside ``path``; on success it replaces ``path``.

    Parameters
    ----------
    path : path-like
        The final file; its folder is created if missing.
    suffix : str, optional
        Suffix of the temp file (default: that of ``path``; ``np.savez`` needs ".npz").
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TEMP_PREFIX,
                               suffix=path.suffix if suffix is None else suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: the prefix of atomic_path's temp files
TEMP_PREFIX = ".tmp-"


def remove_stale_temporaries(folder: str | os.PathLike) -> int:
    """Delete the temp files a killed writer left in ``folder`` (atomic_path's, never a
    finished file); returns how many. Call it only while no other writer can be at
    work there (e.g. under a sweep's or suite's folder lock)."""
    n = 0
    for f in Path(folder).glob(f"{TEMP_PREFIX}*"):
        if f.is_file():
            f.unlink(missing_ok=True)
            n += 1
    return n


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")
    return Path(path)


def to_jsonable(value: Any) -> Any:
    """``value`` as strict JSON data.

    numpy arrays and scalars become lists and numbers, tuples lists, mapping keys
    strings; non-finite floats become None (strict JSON has no NaN); anything else
    that JSON cannot hold (a model object, a callable) becomes its ``repr``.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        return to_jsonable(value.tolist())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bool | int | str) or value is None:
        return value
    return repr(value)


def write_json(path: str | os.PathLike, doc: Any, indent: int | None = 2) -> Path:
    """Write ``to_jsonable(doc)`` as strict JSON to ``path`` atomically; returns the path."""
    return atomic_write_text(path, json.dumps(to_jsonable(doc), indent=indent,
                                              allow_nan=False) + "\n")


def output_folder(path: str | os.PathLike) -> Path:
    """``path`` as an output folder: refused (ConfigError naming ``--out``) when a file
    of that name is in the way; not created here."""
    from .errors import ConfigError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder (a file of that name exists)")
    return out


def finished_json(path: str | os.PathLike, key: str) -> bool:
    """Whether ``path`` is a finished point file of a resumable study: readable JSON, an
    object holding ``key`` (a file a killed run left unwritten or half-written is not)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and key in doc


@contextmanager
def read_npz(path: str | os.PathLike, what: str) -> Iterator[Any]:
    """Open an ``.npz`` written by nsmc (``what`` names the writer, e.g.
    ``"SimulationResult.save"``) without ever unpickling: a file that is not such an
    archive, or lacks an entry read in the block, is a ConfigError naming the path
    (never numpy's hint to load it unsafely)."""
    from .errors import ConfigError

    allowed = f"an .npz file written by {what}"
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, EOFError):  # not a zip archive: numpy took it for a pickle
        raise ConfigError("path", os.fspath(path), f"{allowed} (this is not an .npz "
                                                   "archive)") from None
    with z:
        try:
            yield z
        except ConfigError:
            raise
        except KeyError as exc:  # an entry nsmc writes is missing
            raise ConfigError("path", os.fspath(path),
                              f"{allowed} ({exc.args[0] if exc.args else exc})") from None
        except ValueError as exc:  # an object array (numpy's message suggests unpickling)
            why = ("it holds pickled objects, which nsmc never loads" if "pickle" in str(exc)
                   else " ".join(str(exc).split())[:80])
            raise ConfigError("path", os.fspath(path), f"{allowed} ({why})") from None
