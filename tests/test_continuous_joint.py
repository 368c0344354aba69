"""A URDF with a continuous joint (nq = 2, nv = 1 in Pinocchio) is accepted: the plant's
coordinate is the angle, and its dynamics equal Pinocchio's on the (cos, sin)
configuration and those of the same arm with that joint revolute."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from nsmc.plants.pinocchio_plant import PinocchioPlant  # noqa: E402

URDF = Path(__file__).parent / "data" / "continuous_wrist.urdf"


def test_continuous_joint_dynamics_equal_pinocchios():
    plant = PinocchioPlant.from_urdf(URDF)
    assert plant.n_joints == 3 and plant.model.nq == 3
    assert plant.joint_names == ("shoulder", "elbow", "wrist")
    np.testing.assert_array_equal(plant.tau_max, [40.0, 20.0, 3.0])
    raw = pin.buildModelFromUrdf(str(URDF))
    assert raw.nq == 4 and raw.nv == 3
    data = raw.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-7, 7, 3)  # past +-pi on the continuous joint
        dq, tau = rng.normal(size=3), rng.normal(size=3)
        qc = np.array([q[0], q[1], np.cos(q[2]), np.sin(q[2])])
        np.testing.assert_allclose(plant.mass_matrix(q), pin.crba(raw, data, qc),
                                   rtol=1e-12, atol=1e-15)
        ddq = pin.aba(raw, data, qc, dq, tau - plant.friction(dq))
        np.testing.assert_allclose(plant.forward_dynamics(q, dq, tau), ddq, rtol=1e-11,
                                   atol=1e-12)


def test_same_as_the_revolute_twin(tmp_path):
    text = URDF.read_text()
    twin = tmp_path / "revolute.urdf"
    twin.write_text(text.replace('type="continuous"', 'type="revolute"').replace(
        '<limit effort="3" velocity="10"/>',
        '<limit lower="-100" upper="100" effort="3" velocity="10"/>'))
    a, b = PinocchioPlant.from_urdf(URDF), PinocchioPlant.from_urdf(twin)
    q, dq = np.array([0.2, -0.4, 5.0]), np.array([0.3, -0.2, 1.0])
    x1 = a.advance(q, dq, np.array([1.0, 0.5, 0.1]), 1e-3)
    x2 = b.advance(q, dq, np.array([1.0, 0.5, 0.1]), 1e-3)
    np.testing.assert_array_equal(x1[0], x2[0])
    np.testing.assert_array_equal(x1[1], x2[1])
