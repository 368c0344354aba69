"""The compiled loops, and which one runs a plant: chosen by what the plant offers.

A compiled loop integrates the plant's dynamics from arrays the plant hands over; the
capability is the method that hands them over, not the plant's class:

* ``two_link_parameters()``: the analytic arm's parameter vector
  (:meth:`~nsmc.plants.two_link.TwoLinkArm.two_link_parameters`), run by
  :func:`~nsmc.sim.loop.arm_closed_loop`;
* ``rigid_body_model()``: a :class:`~nsmc.plants.rigid_body.RigidBodyModel` (every
  :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant` of revolute and prismatic joints
  offers one), run by :func:`~nsmc.sim.rigid_loop.rigid_closed_loop`.

A run is compiled when the controller's step is its registered kernel and the plant,
the post-change plant and (for a model-based controller) the nominal model all offer
the same loop's arrays for the plant's joint count. A method returning None declines
(e.g. a subclass that redefines the dynamics the arrays describe).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled import KernelRef
from ..controllers.base import Controller
from ..controllers.registry import spec_of
from ..plants.rigid_body import rigid_body_model
from .loop import arm_closed_loop, arm_closed_loop_batch, loop_ref
from .rigid_loop import rigid_closed_loop, rigid_closed_loop_batch, rigid_loop_ref


@dataclass(frozen=True)
class CompiledLoop:
    """One compiled loop: its name, the plant's arrays it integrates (``arrays(plant,
    m)``, None if the plant does not offer them for m joints), its single-run and batch
    kernels, the reference by which it calls a controller's step, and how per-run
    arrays stack over a batch."""

    name: str
    arrays: Callable[[Any, int], Any]
    single: Any
    batch: Any
    step_ref: Callable[[Any], KernelRef]
    stack: Callable[[Sequence[Any]], Any]


def _two_link_arrays(plant: Any, m: int) -> Any:
    get = getattr(plant, "two_link_parameters", None)
    p = get() if callable(get) and m == 2 else None
    return np.asarray(p, float) if p is not None else None


def _rigid_body_arrays(plant: Any, m: int) -> Any:
    rb = rigid_body_model(plant)
    return (rb.topo, rb.body, rb.glob) if rb is not None and rb.n_joints == m else None


def _stack_trees(trees: Sequence[Any]) -> Any:
    return tuple(np.stack(parts) for parts in zip(*trees, strict=True))


LOOPS = (
    CompiledLoop("two_link", _two_link_arrays, arm_closed_loop, arm_closed_loop_batch,
                 loop_ref, np.stack),
    CompiledLoop("rigid_body", _rigid_body_arrays, rigid_closed_loop,
                 rigid_closed_loop_batch, rigid_loop_ref, _stack_trees),
)


def uses_builtin_step(controller: Controller) -> bool:
    """True if the controller's step is its registered compiled kernel (not overridden
    in Python)."""
    cls = type(controller)
    return (spec_of(cls) is not None and cls.step is Controller.step
            and cls.nominal_terms is Controller.nominal_terms)


@dataclass(frozen=True)
class CompiledModels:
    """The arrays a compiled run integrates: the plant's, the post-change plant's and
    the nominal model's (the plant's own for a controller without a model: unread)."""

    loop: CompiledLoop
    plant: Any
    after: Any
    nominal: Any


def compiled_models(plant: Any, controller: Controller,
                    change_plant: Any = None) -> CompiledModels | None:
    """The compiled loop that runs ``controller`` on ``plant`` (then ``change_plant``)
    and its arrays, or None if none applies (module docstring); compiles nothing."""
    if not uses_builtin_step(controller):
        return None
    m = int(plant.n_joints)
    for loop in LOOPS:
        own = loop.arrays(plant, m)
        if own is None:
            continue
        after = own if change_plant is None else loop.arrays(change_plant, m)
        nominal = own
        if controller.needs_model:
            nominal = loop.arrays(getattr(controller, "nominal", None), m)
        if after is not None and nominal is not None:
            return CompiledModels(loop, own, after, nominal)
    return None
