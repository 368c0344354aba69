"""Named blocks of flat vectors: the one declaration of a learned-state layout
(:class:`StateLayout`) and of a compiled parameter vector (:class:`ParamLayout`).

A controller's learned state lives in one float64 vector (what the compiled step
reads and writes); a :class:`StateLayout` names its blocks, in order, with their
shapes, and gives offsets, views and loading by name. Blocks after the learned ones
may be scratch (not part of :meth:`Controller.get_state`).
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np


class StateLayout:
    """Consecutive named blocks of a flat vector.

    Parameters
    ----------
    blocks : sequence of (name, shape)
        In storage order; each block holds ``prod(shape)`` values, row-major.
    n_learned : int, optional
        How many leading blocks are learned state (default all); the rest is scratch.
    """

    def __init__(self, blocks: Sequence[tuple[str, tuple[int, ...]]],
                 n_learned: int | None = None) -> None:
        self.blocks = [(str(n), tuple(int(d) for d in shp)) for n, shp in blocks]
        self.n_learned = len(self.blocks) if n_learned is None else int(n_learned)
        offsets = [0]
        for _, shp in self.blocks:
            offsets.append(offsets[-1] + int(np.prod(shp)))
        self.offsets = offsets

    @property
    def size(self) -> int:
        """Length of the whole vector (learned blocks and scratch)."""
        return self.offsets[-1]

    def learned(self) -> dict[str, tuple[int, tuple[int, ...]]]:
        """name -> (offset, shape) of the learned blocks."""
        return {n: (self.offsets[i], shp)
                for i, (n, shp) in enumerate(self.blocks[:self.n_learned])}

    def views(self, s: np.ndarray) -> dict[str, np.ndarray]:
        """Views of the learned blocks of ``s``, by name, in their shapes."""
        return {n: s[o:o + int(np.prod(shp))].reshape(shp)
                for n, (o, shp) in self.learned().items()}

    def load(self, s: np.ndarray, state: Mapping[str, np.ndarray]) -> None:
        """Write blocks into ``s`` by name (ValueError on an unknown name or shape)."""
        layout = self.learned()
        for k, v in state.items():
            if k not in layout:
                raise ValueError(f"state block {k!r} is not one of {sorted(layout)}")
            o, shp = layout[k]
            a = np.asarray(v, dtype=float)
            if a.shape != shp:
                raise ValueError(f"state block {k!r} has shape {a.shape}, expected {shp}")
            s[o:o + a.size] = a.ravel()


class Slot:
    """A named run of ``width`` scalar slots of a parameter vector, and how it is packed:
    ``pack(values)`` from the validated hyperparameters (default: the hyperparameter of
    the same name)."""

    def __init__(self, name: str, width: int = 1, pack: Callable[[Mapping[str, Any]], Any]
                 | None = None, doc: str = "") -> None:
        self.name = name
        self.width = int(width)
        self.pack = pack
        self.doc = doc

    def value(self, values: Mapping[str, Any]) -> Any:
        return values[self.name] if self.pack is None else self.pack(values)


class ParamLayout:
    """A compiled parameter vector ``p``: named scalar slots from 0 (:class:`Slot`),
    spare slots up to ``header``, then named blocks (the arrays, row-major, shapes for
    one joint count). The one declaration of a controller's ``p``: the kernels index it
    through :attr:`index` (a named tuple of constants, frozen into the compiled code),
    :meth:`pack` writes it, and the C export takes its macros from :meth:`macros`.

    Parameters
    ----------
    slots : sequence of Slot
        In storage order from slot 0.
    header : int
        Where the blocks start (slots between the last one and this are spare, zero).
    blocks : sequence of (name, shape, pack)
        In storage order; ``pack(values)`` gives the block's array (None: the
        hyperparameter of the same name).
    """

    def __init__(self, slots: Sequence[Slot], header: int,
                 blocks: Sequence[tuple[str, tuple[int, ...],
                                        Callable[[Mapping[str, Any]], Any] | None]] = ()
                 ) -> None:
        self.slots = list(slots)
        starts = [0]
        for sl in self.slots:
            starts.append(starts[-1] + sl.width)
        if starts[-1] > header:
            raise ValueError(f"{starts[-1]} slots do not fit a header of {header}")
        self.header = int(header)
        self.starts = dict(zip((sl.name for sl in self.slots), starts, strict=False))
        self.index: Any = namedtuple("Slots", list(self.starts))(  # type: ignore[misc]
            **self.starts)
        self.blocks = [(str(n), tuple(int(d) for d in shp), f) for n, shp, f in blocks]
        offsets = [self.header]
        for _, shp, _ in self.blocks:
            offsets.append(offsets[-1] + int(np.prod(shp)))
        self.offsets = offsets

    @property
    def size(self) -> int:
        return self.offsets[-1]

    def with_blocks(self, blocks: Sequence[tuple[str, tuple[int, ...],
                                                 Callable[[Mapping[str, Any]], Any] | None]]
                    ) -> ParamLayout:
        """The same slots with these blocks (their shapes for one joint count)."""
        return ParamLayout(self.slots, self.header, blocks)

    def slot_of(self, name: str) -> int:
        return self.starts[name]

    def pack(self, values: Mapping[str, Any]) -> np.ndarray:
        """``p`` from the validated hyperparameters: every slot and block by its rule."""
        p = np.zeros(self.size)
        for sl in self.slots:
            i = self.starts[sl.name]
            p[i:i + sl.width] = sl.value(values)
        for (name, shp, f), o in zip(self.blocks, self.offsets, strict=False):
            a = values[name] if f is None else f(values)
            p[o:o + int(np.prod(shp))] = np.asarray(a, dtype=float).ravel()
        return p

    def unpacked(self, p: np.ndarray) -> dict[str, float | np.ndarray]:
        """Each slot's value(s) in ``p``, by name (a width-1 slot as a float)."""
        return {sl.name: (float(p[i]) if sl.width == 1 else p[i:i + sl.width].copy())
                for sl, i in zip(self.slots, self.starts.values(), strict=True)}

    def macros(self, prefix: str) -> dict[str, int]:
        """``<prefix><NAME>`` -> slot index, for every slot, and ``<prefix>HEADER``."""
        out = {f"{prefix}{n.upper()}": i for n, i in self.starts.items()}
        out[f"{prefix}HEADER"] = self.header
        return out
