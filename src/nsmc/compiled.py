"""The one numba policy of the package, and typed references to registered kernels.

Every compiled function goes through :func:`kernel`: ``njit`` with the on-disk cache on
and ``error_model="numpy"`` (a division by zero gives inf/nan, which the simulator
reports as a non-finite torque, instead of raising inside a loop).

A compiled loop that must run *any* registered controller step cannot take the step
as a plain argument (a numba dispatcher's type is keyed on the dispatcher object, which
differs in every process, so the loop would never be found in the cache) nor branch
over a hand-kept list of kinds (closed for extension). It takes a :class:`KernelRef`
instead: the kernel, whose numba type is a dispatcher type keyed on the kernel's name
*and a digest of the source files it compiles from*. Calling ``ref(...)`` in the loop
is a direct call of the kernel (an overload layer in between cost ~0.13 us per call,
measured), so

* one loop serves every controller, each a cached specialisation of it, and a new
  controller needs no edit of the loop;
* an edited kernel source gives a new type name, hence a new cache key: a cached loop
  can never run a stale kernel (numba's own cache checks only the loop's file).

Where compiled code is cached: where numba puts it (``NUMBA_CACHE_DIR`` if set and
writable, else ``__pycache__`` beside the sources if writable, else the user's cache
folder, ``~/.cache/numba`` on Linux). If none of these can be written (a read-only
install and an unwritable home), the kernels are cached in a private folder of this
user in the temporary directory (``nsmc-numba-cache-<uid>``, mode 0700, refused if
another user owns it or can write it, as numba's cache files are pickles); failing
that, in a folder of the process removed at its exit, after one warning
(:class:`CacheWarning`: every process compiles again). Importing nsmc never fails
for want of a cache folder (``nsmc/__init__.py`` imports this module first, so the
fallback is in place before any kernel is defined).
"""

from __future__ import annotations

import hashlib
import inspect
import os
import stat
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import njit, types
from numba.core.registry import CPUDispatcher
from numba.extending import NativeValue, models, register_model, typeof_impl, unbox

__all__ = ["CacheWarning", "KernelRef", "cache_folder", "is_cached", "kernel",
           "source_digest", "source_files"]


def kernel(fn: Callable[..., Any] | None = None, *, inline: bool = False,
           parallel: bool = False) -> Any:
    """Compile ``fn`` with the package's numba policy (usable as ``@kernel`` or
    ``@kernel(inline=True)``).

    ``inline=True`` inlines the function into its callers at numba's IR level (for
    tiny helpers such as offset tables, so constant sizes fold).
    """
    opts: dict[str, Any] = {"cache": True}
    if parallel:
        opts["parallel"] = True
    else:
        opts["error_model"] = "numpy"
    if inline:
        opts["inline"] = "always"

    def wrap(f: Callable[..., Any]) -> Any:
        return _cached_njit(f, opts)

    return wrap if fn is None else wrap(fn)


# --------------------------------------------------------------------------------------
# The on-disk cache: numba's locations, else a private temporary folder, else none
# --------------------------------------------------------------------------------------
class CacheWarning(UserWarning):
    """Compiled kernels cannot be cached on disk: every process compiles them again."""


_NO_LOCATOR = "no locator available"
_fallback: dict[str, Any] = {}  # "folder": the private folder (or None), decided once


def _cached_njit(f: Callable[..., Any], opts: dict[str, Any]) -> Any:
    try:
        return njit(**opts)(f)
    except RuntimeError as exc:  # no writable cache folder at all (see the module doc)
        if _NO_LOCATOR not in str(exc):
            raise
    _warn_uncached()
    return njit(**{**opts, "cache": False})(f)


def _private_cache_folder() -> Path | None:
    """``<tmp>/nsmc-numba-cache-<uid>``, made with mode 0700, if it is this user's alone
    (cache files are pickles: loading ones another user can write would run their
    code); else a folder of this process only, removed at exit (one warning: nothing
    persists); None if not even that can be made. Decided once."""
    if "folder" in _fallback:
        return _fallback["folder"]
    folder: Path | None = None
    uid = os.getuid() if hasattr(os, "getuid") else None
    try:
        owner = str(uid) if uid is not None else os.environ.get("USERNAME", "user")
        path = Path(tempfile.gettempdir()) / f"nsmc-numba-cache-{owner}"
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
        private = stat.S_ISDIR(st.st_mode) and (uid is None or (
            st.st_uid == uid and not st.st_mode & 0o077))
        if private:
            tempfile.TemporaryFile(dir=path).close()
            folder = path
    except OSError:
        folder = None
    if folder is None:
        try:
            folder = Path(tempfile.mkdtemp(prefix="nsmc-numba-cache-"))
        except OSError:
            folder = None
        else:
            import atexit
            import shutil

            atexit.register(shutil.rmtree, folder, ignore_errors=True)
        _warn_uncached()
    _fallback["folder"] = folder
    return folder


def _install_private_folder_locator() -> None:
    """Give numba a last cache location to try, after its own: the private folder. It
    is asked only for files none of numba's locations can take (so every kernel of the
    package, those compiled with ``numba.njit`` directly included, and nothing else
    changes place); numba's internals being other than known here, nothing is
    installed."""
    try:
        from numba.core import caching as numba_caching

        caching: Any = numba_caching  # names public in recent numba, underscored before
        base = getattr(caching, "UserProvidedCacheLocator", None) or \
            caching._UserProvidedCacheLocator
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
        locators = impl._locator_classes
    except (ImportError, AttributeError):
        return
    if any(getattr(c, "nsmc_private_folder", False) for c in locators):
        return

    class PrivateFolderLocator(base):  # type: ignore[misc, valid-type]
        nsmc_private_folder = True

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(str(_fallback["folder"]),
                                            self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if _private_cache_folder() is None:
                return None
            # the source-file locator's own check (makes the folder, tries a write),
            # without the user-provided locator's NUMBA_CACHE_DIR condition
            return super(base, cls).from_function(py_func, py_file)

    locators.append(PrivateFolderLocator)


_install_private_folder_locator()


def _warn_uncached() -> None:
    if _fallback.get("warned"):
        return
    _fallback["warned"] = True
    # warn_explicit with no source line to show: the warning is one line
    warnings.warn_explicit(
        "no private writable folder for numba's cache (tried NUMBA_CACHE_DIR, the "
        "package's __pycache__, the user cache folder and "
        f"{Path(tempfile.gettempdir()) / 'nsmc-numba-cache-<uid>'}): kernels are compiled "
        "again in every process; set NUMBA_CACHE_DIR to a writable folder",
        CacheWarning, "nsmc", 0)


def cache_folder(fn: Any) -> Path | None:
    """The folder holding ``fn``'s compiled code on disk (a :func:`kernel`), or None if
    it is not cached on disk."""
    path = getattr(getattr(fn, "_cache", None), "cache_path", None)
    return Path(path) if path else None


def is_cached(fn: Any, marker: str = "") -> bool | None:
    """Whether numba's on-disk cache holds ``fn`` compiled from its current source (and,
    with ``marker``, a specialisation whose argument types name ``marker``, e.g. a
    :class:`KernelRef`'s key). Reads the index file only (cheap). None if ``fn`` is not
    cached on disk or numba's cache layout is not the one known here."""
    cache: Any = getattr(fn, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    if index is None:
        return None
    try:
        data = Path(index).read_bytes()
        stamp = cache._impl.locator.get_source_stamp()
    except FileNotFoundError:
        return False
    except (OSError, AttributeError):
        return None
    # the index pickles numba's version, the source's stamp (its SHA-256 in recent
    # numba; a stamp of another form is not looked for) and the signatures compiled
    fresh = stamp in data if isinstance(stamp, bytes) else True
    return fresh and (not marker or marker.encode() in data)


# --------------------------------------------------------------------------------------
# Source digests: which files a compiled kernel is built from
# --------------------------------------------------------------------------------------
def _dispatchers_used(py_func: Callable[..., Any]) -> list[Any]:
    """Compiled functions that ``py_func`` names as globals (its direct callees)."""
    g = py_func.__globals__
    names = set(py_func.__code__.co_names)
    for const in py_func.__code__.co_consts:  # nested code objects (closures, lambdas)
        if inspect.iscode(const):
            names.update(const.co_names)
    return [g[n] for n in sorted(names) if isinstance(g.get(n), CPUDispatcher)]


def source_files(*kernels: Any) -> list[Path]:
    """The source files of ``kernels`` and, transitively, of every compiled function
    they call by a global name, sorted and without repeats."""
    seen: set[Path] = set()
    todo = list(kernels)
    done: set[int] = set()
    while todo:
        k = todo.pop()
        if id(k) in done:
            continue
        done.add(id(k))
        py = k.py_func
        src = inspect.getsourcefile(py)
        if src is not None:
            seen.add(Path(src).resolve())
        todo.extend(_dispatchers_used(py))
    return sorted(seen)


def source_digest(*kernels: Any, files: tuple[Path, ...] = ()) -> str:
    """SHA-256 (hex, 16 characters) of the source files of ``kernels`` (see
    :func:`source_files`) and of ``files``."""
    h = hashlib.sha256()
    for f in sorted(set(source_files(*kernels)) | {Path(p).resolve() for p in files}):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------------------
# KernelRef: a kernel passed to a compiled loop by type
# --------------------------------------------------------------------------------------
class KernelRefType(types.Dispatcher):
    """numba type of a :class:`KernelRef`: the type of a compiled function (so a loop
    calls it directly, as if it named the kernel), identified by the kernel's key
    instead of the dispatcher object's identity (which differs in every process and
    would defeat numba's on-disk cache)."""

    def __init__(self, dispatcher: Any, key: str) -> None:
        self.kernel_key = key
        super().__init__(dispatcher)
        self.name = f"KernelRef({key})"

    # numba interns types by key, so a later KernelRef of the same key gets the first
    # instance: its dispatcher must outlive it. numba's own Dispatcher type keeps only
    # a weak reference (and pickles it), and a dispatcher rebuilt by unpickling (a Dask
    # worker, a cache index being read) can be collected at once, after which saving
    # the loop's cache index failed with "underlying object has vanished".
    def _store_object(self, obj: Any) -> None:
        super()._store_object(obj)  # type: ignore[misc]  # numba has no stubs for it
        self._strong = obj

    def _get_object(self) -> Any:
        return self._strong

    def __reduce__(self) -> tuple[Any, ...]:
        # pickled as (dispatcher, key) and rebuilt through the constructor, so that the
        # rebuilt type holds its dispatcher too and is interned like any other
        return (_kernel_ref_type, (self._strong, self.kernel_key))

    @property
    def key(self) -> str:  # type: ignore[override]
        return self.kernel_key

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.key == other.key  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash(self.key)


def _kernel_ref_type(dispatcher: Any, key: str) -> KernelRefType:
    return KernelRefType(dispatcher, key)


register_model(KernelRefType)(models.OpaqueModel)


@unbox(KernelRefType)
def _unbox_kernel_ref(typ: Any, obj: Any, c: Any) -> Any:
    return NativeValue(c.context.get_dummy_value())  # carries no data: all is in the type


class KernelRef:
    """A reference to a compiled kernel that compiled loops call, typed by its key.

    In compiled code ``ref(...)`` calls the kernel directly (no indirection: the
    same machine code as naming the kernel).

    Parameters
    ----------
    name : str
        A readable name (the registry's kind, e.g. ``"nsmc"``).
    fn : numba dispatcher
        The kernel.
    files : tuple of path
        Further source files compiled into the loop alongside this kernel (e.g. the
        plant's kernels): a change in any of them also changes the key.
    """

    def __init__(self, name: str, fn: Any, files: tuple[Path, ...] = ()) -> None:
        self.name = name
        self.fn = fn
        self.key = f"{name}:{source_digest(fn, files=files)}"
        self.numba_type = KernelRefType(fn, self.key)

    def __repr__(self) -> str:
        return f"KernelRef({self.key!r})"

    def __call__(self, *args: Any) -> Any:
        return self.fn(*args)

    def __reduce__(self) -> tuple[Any, ...]:
        # rebuilt by name in another process (Dask workers): the same source, same key
        module = sys.modules[self.fn.py_func.__module__]
        return (_rebuild_ref, (self.name, module.__name__, self.fn.py_func.__name__))


def _rebuild_ref(name: str, module: str, fn_name: str) -> KernelRef:
    import importlib

    return KernelRef(name, getattr(importlib.import_module(module), fn_name))


@typeof_impl.register(KernelRef)
def _typeof_kernel_ref(val: KernelRef, c: Any) -> KernelRefType:
    return val.numba_type
