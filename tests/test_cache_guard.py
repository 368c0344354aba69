"""The compiled loop's cache cannot outlive the kernels it was compiled with.

numba keys a cached function on its own file only; the loop compiles the controller's
and the arm's kernels into itself, so it takes the controller as a KernelRef whose type
name carries a digest of every source file compiled in. These tests check that the
digest covers those files and changes with any of them.
"""

from pathlib import Path

import numpy as np

import nsmc
from nsmc.compiled import KernelRef, source_digest, source_files
from nsmc.controllers import NSMC, SMC, controller_specs
from nsmc.plants import TwoLinkArm
from nsmc.sim.loop import ARM_KERNEL_SOURCES, loop_ref

SRC = Path(nsmc.__file__).parent.resolve()


def test_kernel_sources_cover_transitive_callees():
    nsmc_files = source_files(controller_specs()["nsmc"].kernel)
    assert SRC / "controllers" / "nsmc_kernel.py" in nsmc_files
    # h(S) lives in switching.py and is compiled into the NSMC step
    assert SRC / "controllers" / "switching.py" in nsmc_files
    smc_files = source_files(controller_specs()["smc"].kernel)
    assert SRC / "controllers" / "switching.py" in smc_files
    assert SRC / "controllers" / "nsmc_kernel.py" not in smc_files


def test_loop_key_covers_the_arm_and_the_controller():
    assert SRC / "plants" / "two_link.py" in ARM_KERNEL_SOURCES
    ref = loop_ref(controller_specs()["nsmc"])
    expected = source_digest(controller_specs()["nsmc"].kernel, files=ARM_KERNEL_SOURCES)
    assert ref.key == f"nsmc:{expected}"
    assert ref.numba_type.name == f"KernelRef(nsmc:{expected})"


def test_digest_changes_when_a_compiled_source_changes(tmp_path):
    """The same kernel with one more source file (or an edited one) gets another key."""
    spec = controller_specs()["pd"]
    a = KernelRef("pd", spec.kernel)
    f = tmp_path / "extra.py"
    f.write_text("x = 1\n")
    b = KernelRef("pd", spec.kernel, files=(f,))
    f.write_text("x = 2\n")
    c = KernelRef("pd", spec.kernel, files=(f,))
    assert len({a.key, b.key, c.key}) == 3


def test_two_controllers_are_two_cached_specialisations():
    """Different kernels give different loop types; the loop runs each one's own law
    (as the Python engine, which calls each controller's step, does)."""
    from nsmc.sim import simulate
    from nsmc.trajectories import paper_reference

    arm = TwoLinkArm.paper()
    runs = {}
    for name, make in (("nsmc", NSMC.paper), ("smc", lambda: SMC(nominal=TwoLinkArm.paper()))):
        for engine in ("compiled", "python"):
            runs[name, engine] = simulate(arm, make(), paper_reference(), 0.2,
                                          initial_error=[0.1, 0.1], engine=engine)
            assert runs[name, engine].params["engine"] == engine
        assert np.array_equal(runs[name, "compiled"].u, runs[name, "python"].u)
    assert not np.array_equal(runs["nsmc", "compiled"].u, runs["smc", "compiled"].u)
    assert loop_ref(controller_specs()["nsmc"]).key != loop_ref(controller_specs()["smc"]).key


def test_a_kernel_ref_type_outlives_the_dispatcher_it_was_made_for():
    """numba interns types by key: a KernelRefType first made for a dispatcher that is
    then collected (one rebuilt by unpickling in a worker) must still pickle, as the
    loop's cache index does when it is saved."""
    import gc

    from numba import njit
    from numba.core.serialize import dumps

    from nsmc.compiled import KernelRefType

    def make():
        @njit
        def f(x):
            return x
        return f

    d = make()
    first = KernelRefType(d, "probe:outlives")
    del d
    gc.collect()
    again = KernelRefType(make(), "probe:outlives")
    assert again is first  # interned
    assert dumps(again)  # raised ReferenceError before
    assert again.dispatcher.py_func.__name__ == "f"


def test_a_kernel_ref_type_pickles_as_its_dispatcher_and_key():
    """Rebuilt from a pickle (as numba reads a cache index), the type is the interned one
    and holds a live dispatcher."""
    from numba.core.serialize import dumps, loads

    from nsmc.compiled import KernelRef
    from nsmc.controllers.pd import pd_step

    ref = KernelRef("pd", pd_step)
    t = loads(dumps(ref.numba_type))
    assert t is ref.numba_type
    assert t.dispatcher is pd_step
    assert dumps(t)
