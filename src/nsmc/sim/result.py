"""Simulation results: named arrays, the scenario's parameters, success and message.

Saved as an ``.npz`` of the arrays plus a JSON string of everything else, written
atomically (temp file + rename); :meth:`SimulationResult.load` restores it exactly.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_path, read_npz


class SimulationError(RuntimeError):
    """A run that did not complete (diverged, non-finite torque, a failure in a
    controller's or plant's code); the message says what and when."""


ARRAY_FIELDS = ("t", "q", "dq", "q_d", "dq_d", "ddq_d", "u", "q_meas", "dq_meas")


@dataclass(frozen=True)
class LoopState:
    """What the sampled-data loop remembers between samples (as Drake's Context holds
    a discrete system's state), so a run continued from a result is exact.

    Attributes
    ----------
    k : int
        Samples run since the run began (the sensor model's first sample has no
        previous position to difference; the noise stream is taken up at k).
    u_prev : ndarray (m,)
        The last command, applied at the next sample under a one-sample delay, N m.
    q_meas_prev : ndarray (m,)
        The last measured position, for velocity by backward difference, rad.
    estimator : ndarray (2m,)
        The velocity estimator's state (Levant: [z0 (rad), z1 (rad/s)]).
    """

    k: int
    u_prev: np.ndarray
    q_meas_prev: np.ndarray
    estimator: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def start(cls, m: int) -> LoopState:
        """The memories at the start of a run."""
        return cls(k=0, u_prev=np.zeros(m), q_meas_prev=np.zeros(m),
                   estimator=np.zeros(2 * m))

    def to_array(self) -> np.ndarray:
        """[u_prev, q_meas_prev, estimator] as the compiled loop keeps them (4m,)."""
        m = self.u_prev.size
        est = self.estimator if self.estimator.size == 2 * m else np.zeros(2 * m)
        return np.concatenate([self.u_prev, self.q_meas_prev, est])

    @classmethod
    def from_array(cls, k: int, mem: np.ndarray) -> LoopState:
        m = mem.size // 4
        return cls(k=int(k), u_prev=mem[:m].copy(), q_meas_prev=mem[m:2 * m].copy(),
                   estimator=mem[2 * m:].copy())


@dataclass
class SimulationResult:
    """Result of one closed-loop run.

    Attributes
    ----------
    t : ndarray (N,)
        Sample instants t_k, s.
    q, dq : ndarray (N, m)
        True joint positions (rad) and velocities (rad/s) at t_k.
    q_d, dq_d, ddq_d : ndarray (N, m)
        Reference at t_k (rad, rad/s, rad/s^2).
    u : ndarray (N, m)
        Torque applied to the plant over [t_k, t_k+1) (after delay and saturation), N m.
    q_meas, dq_meas : ndarray (N, m)
        What the controller saw at t_k (after quantisation and noise).
    diagnostics : dict of ndarray
        Controller diagnostics per sample: ``S``, ``U_eq``, ``U_c`` (N, m), ``G`` (N, m, 2m),
        ``K`` (N, m, m), and ``u_cmd`` (N, m) the controller's output before delay and
        saturation.
    x_final : ndarray (2m,)
        State at t_N (after the last sample's hold), for continuing a run.
    success : bool
        False if the run ended early (divergence, non-finite torque).
    message : str
        What happened, empty on success.
    params : dict
        The scenario's parameters (JSON-serialisable).
    loop_state : LoopState
        The loop's memories after the last sample (for ``simulate(continue_from=...)``).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    u: np.ndarray
    q_meas: np.ndarray
    dq_meas: np.ndarray
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    x_final: np.ndarray = field(default_factory=lambda: np.zeros(0))
    success: bool = True
    message: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    loop_state: LoopState = field(default_factory=lambda: LoopState.start(0))

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])

    @property
    def e(self) -> np.ndarray:
        """Position error q_d - q (rad)."""
        return self.q_d - self.q

    @property
    def de(self) -> np.ndarray:
        """Velocity error q_d' - q' (rad/s)."""
        return self.dq_d - self.dq

    @property
    def Ts(self) -> float:
        return float(self.params.get("Ts", self.t[1] - self.t[0] if self.t.size > 1 else 0.0))

    def window(self, t0: float, t1: float) -> SimulationResult:
        """The samples with t0 <= t < t1 (a view-free copy of the slice)."""
        k = (self.t >= t0 - 1e-12) & (self.t < t1 - 1e-12)
        arrays = {f: getattr(self, f)[k] for f in ARRAY_FIELDS}
        return SimulationResult(**arrays, diagnostics={n: d[k] for n, d in
                                                        self.diagnostics.items()},
                                x_final=self.x_final, success=self.success,
                                message=self.message, params=self.params)

    def save(self, path: str | os.PathLike, compressed: bool = False) -> Path:
        """Write to ``path`` (.npz, zip-compressed if ``compressed``) atomically; returns
        the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"success": self.success, "message": self.message, "params": self.params,
                "diagnostics": sorted(self.diagnostics)}
        arrays = {f: getattr(self, f) for f in ARRAY_FIELDS}
        arrays.update({f"diag__{k}": v for k, v in self.diagnostics.items()})
        arrays["x_final"] = self.x_final
        arrays["loop__k"] = np.array(self.loop_state.k, dtype=np.int64)
        arrays["loop__u_prev"] = self.loop_state.u_prev
        arrays["loop__q_meas_prev"] = self.loop_state.q_meas_prev
        arrays["loop__estimator"] = self.loop_state.estimator
        with atomic_path(path, suffix=".npz") as tmp:
            (np.savez_compressed if compressed else np.savez)(
                tmp, __meta__=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        with read_npz(path, "SimulationResult.save") as z:
            meta = json.loads(str(z["__meta__"]))
            arrays = {f: z[f] for f in ARRAY_FIELDS}
            diag = {k: z[f"diag__{k}"] for k in meta["diagnostics"]}
            x_final = z["x_final"]
            m = arrays["q"].shape[1] if arrays["q"].ndim == 2 else 0
            loop = (LoopState(int(z["loop__k"]), z["loop__u_prev"], z["loop__q_meas_prev"],
                              z["loop__estimator"])
                    if "loop__k" in z.files else LoopState.start(m))
        return cls(**arrays, diagnostics=diag, x_final=x_final, success=meta["success"],
                   message=meta["message"], params=meta["params"], loop_state=loop)

    def raise_for_status(self) -> SimulationResult:
        """Raise :class:`SimulationError` with the message if the run failed (for
        callers who prefer an exception to the ``success`` flag); returns self."""
        if not self.success:
            raise SimulationError(self.message)
        return self

    @property
    def capabilities(self) -> dict[str, bool]:
        """What the controller that ran has (``params['controller']['capabilities']``):
        ``sliding_variable``, ``equivalent_control``, ``needs_model``, ``learns``."""
        return dict(self.params.get("controller", {}).get("capabilities", {}))

    @property
    def joint_names(self) -> list[str]:
        """The plant's joint names as recorded (joint1..jointm if none)."""
        names = self.params.get("joint_names")
        m = self.n_joints
        return list(names) if names and len(names) == m else [f"joint{i + 1}"
                                                                for i in range(m)]


@dataclass
class BatchResult:
    """B runs of :func:`~nsmc.sim.simulate_batch`: stacked arrays with a leading batch
    axis, and ``batch[b]``, run b as a :class:`SimulationResult`.

    The time grid and reference (``t``, ``q_d``, ``dq_d``, ``ddq_d``) are shared by the
    runs. With ``record=False`` only the last sample is kept (row 0) and the statistics
    ``sse`` (B, m) and ``count`` (B,) carry the error over the requested window. String
    keys (``batch["q"]``) read the stacked fields, as a mapping.
    """

    t: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    q_meas: np.ndarray
    dq_meas: np.ndarray
    diagnostics: dict[str, np.ndarray]
    sse: np.ndarray
    count: np.ndarray
    status: np.ndarray
    n_run: np.ndarray
    x_final: np.ndarray
    success: np.ndarray
    message: list[str]
    loop_memory: np.ndarray
    record: bool
    params: list[dict[str, Any]]

    def __len__(self) -> int:
        return int(self.x_final.shape[0])

    def __getitem__(self, key: int | str) -> Any:
        if isinstance(key, str):
            if key not in self.__dataclass_fields__:
                raise KeyError(key)
            return getattr(self, key)
        b = range(len(self))[key]
        if not self.record:
            raise ValueError("a batch run with record=False keeps no trajectories")
        n = int(self.n_run[b])
        sl = slice(0, n)
        return SimulationResult(
            t=self.t[sl], q=self.q[b, sl], dq=self.dq[b, sl], q_d=self.q_d[sl],
            dq_d=self.dq_d[sl], ddq_d=self.ddq_d[sl], u=self.u[b, sl],
            q_meas=self.q_meas[b, sl], dq_meas=self.dq_meas[b, sl],
            diagnostics={k: v[b, sl] for k, v in self.diagnostics.items()},
            x_final=self.x_final[b].copy(), success=bool(self.success[b]),
            message=self.message[b], params=self.params[b],
            loop_state=LoopState.from_array(n, self.loop_memory[b]))

    def __iter__(self):  # type: ignore[no-untyped-def]
        return (self[b] for b in range(len(self)))
