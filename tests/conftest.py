import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run slow studies")


def pytest_collection_modifyitems(config, items):
    # the longest tests first: with two workers (make test) neither is left running one
    # alone at the end
    items.sort(key=lambda item: item.get_closest_marker("long") is None)
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow study: run with --runslow (make test-all)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# --- the controllers every conformance test runs over -------------------------------------
def controller_cases():
    """name -> factory of a fresh controller: every registered preset built for the paper
    arm by its own rule (configs, reproduce and sweeps build them the same way), plus
    variants that exercise other code paths (an inexact nominal model, three joints; the
    switching functions are presets: smc_sign, smc_sat, smc_sigmoid)."""
    from nsmc.controllers import NSMC, ComputedTorque, build_controller, presets
    from nsmc.plants import TwoLinkArm

    arm = TwoLinkArm.paper()
    cases = {name: (lambda name=name: build_controller(name, arm, 0.002))
             for name in presets()}
    cases.update({
        "nsmc_rate": lambda: NSMC.paper(nn2_increments="rate"),
        "nsmc_3_joints": lambda: NSMC.for_joints(3, U_max=[300.0, 150.0, 50.0],
                                                 nn2_increments="rate"),
        # per-joint hidden groups off the kernel's literal two-joint path
        "nsmc_3_joints_per_joint": lambda: NSMC.for_joints(
            3, U_max=[300.0, 150.0, 50.0], nn2_increments="rate", nn1_bias=True,
            nn1_hidden="per_joint"),
        "computed_torque_mismatch": lambda: ComputedTorque(nominal=arm.scaled(0.9)),
    })
    return cases


def pytest_generate_tests(metafunc):
    """A test asking for ``controller_case`` runs once per entry of controller_cases();
    ``two_link_controller_case`` only over the two-joint ones."""
    for arg, keep in (("controller_case", lambda c: True),
                      ("two_link_controller_case", lambda c: int(c().n_joints) == 2)):
        if arg in metafunc.fixturenames:
            cases = {n: f for n, f in controller_cases().items() if keep(f)}
            metafunc.parametrize(arg, list(cases.values()), ids=list(cases))


# --- registrations: no test leaves one behind ----------------------------------------------
# The built-in registrations, made at import by the package's own modules, are the
# baseline (taken before any test module is imported). A test module that registers at
# import undoes it after its registrations (registries.ModuleRegistrations); a test
# that registers inside a test asks for ``registrations_restored``; any other leftover
# fails the test that left it (and is undone, so that it cannot leak into later tests).
import registries  # noqa: E402  (after MPLBACKEND: the registrants include the plots)

registries.import_registrants()
_BASELINE = registries.snapshot()


def pytest_collection_finish(session):
    found = registries.changes(_BASELINE, registries.snapshot())
    session.config.stash[registries.COLLECTION_LEAKS] = found
    if found:
        registries.restore(_BASELINE)


@pytest.fixture
def registrations_restored():
    """The registries (and the user modules loaded from files) put back after the test."""
    with registries.restored():
        yield


@pytest.fixture(autouse=True)
def _no_registration_left_behind():
    before = registries.snapshot()
    yield
    found = registries.changes(before, registries.snapshot())
    if found:
        registries.restore(before)
        pytest.fail("the test left registrations behind (undone now): " + "; ".join(found)
                    + ". Ask for the fixture registrations_restored (tests/conftest.py).",
                    pytrace=False)
