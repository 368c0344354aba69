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
"""

from __future__ import annotations

import hashlib
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import njit, types
from numba.core.registry import CPUDispatcher
from numba.extending import NativeValue, models, register_model, typeof_impl, unbox

__all__ = ["KernelRef", "kernel", "source_digest", "source_files"]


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
        return njit(**opts)(f)

    return wrap if fn is None else wrap(fn)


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

    @property
    def key(self) -> str:  # type: ignore[override]
        return self.kernel_key

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.key == other.key  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash(self.key)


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
