"""Named blocks of a flat state vector: the one declaration of a learned-state layout.

A controller's learned state lives in one float64 vector (what the compiled step
reads and writes); a :class:`StateLayout` names its blocks, in order, with their
shapes, and gives offsets, views and loading by name. Blocks after the learned ones
may be scratch (not part of :meth:`Controller.get_state`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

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
