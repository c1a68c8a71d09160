import numpy as np
import pytest
from msdpn_core.errors import GeometryError
from msdpn_core.transform import RigidTransform, rotation_from_quaternion, rotation_from_rpy


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _random_transform(seed: int) -> RigidTransform:
    rng = np.random.default_rng(seed)
    return RigidTransform(rotation_from_rpy(*rng.uniform(-np.pi, np.pi, 3)), rng.normal(size=3))


def test_inverse_composes_to_identity():
    t = _random_transform(1)
    assert (t @ t.inverse()).allclose(RigidTransform.identity(), atol=1e-12)
    assert (t.inverse() @ t).allclose(RigidTransform.identity(), atol=1e-12)
    p = np.random.default_rng(2).normal(size=(20, 3))
    np.testing.assert_allclose(t.inverse().apply(t.apply(p)), p, atol=1e-12)


def test_compose_applies_the_right_operand_first():
    a, b = _random_transform(3), _random_transform(4)
    p = np.random.default_rng(5).normal(size=(10, 3))
    np.testing.assert_allclose((a @ b).apply(p), a.apply(b.apply(p)), atol=1e-12)
    np.testing.assert_allclose((a @ b).matrix, a.matrix @ b.matrix, atol=1e-12)


def test_apply_matches_the_homogeneous_matrix():
    t = _random_transform(6)
    p = np.random.default_rng(7).normal(size=(10, 3))
    np.testing.assert_allclose(
        t.apply(p), (t.matrix @ np.c_[p, np.ones(10)].T).T[:, :3], atol=1e-12
    )
    np.testing.assert_allclose(t.apply(p[0]), t.apply(p)[0])
    np.testing.assert_allclose(t.apply_direction(p), p @ t.rotation.T)


def test_matrix_and_kitti_row_round_trip():
    t = _random_transform(8)
    assert RigidTransform.from_matrix(t.matrix).allclose(t, atol=0)
    assert RigidTransform.from_matrix(t.matrix[:3]).allclose(t, atol=0)
    assert RigidTransform.from_kitti_row(t.matrix[:3].ravel()).allclose(t, atol=0)


def test_ssc_matches_hand_built_rotations():
    x, y, z, roll, pitch, yaw = 1.0, -2.0, 0.5, 10.0, -20.0, 30.0
    t = RigidTransform.from_ssc([x, y, z, roll, pitch, yaw])
    expected = _rz(np.deg2rad(yaw)) @ _ry(np.deg2rad(pitch)) @ _rx(np.deg2rad(roll))
    np.testing.assert_allclose(t.rotation, expected, atol=1e-15)
    np.testing.assert_array_equal(t.translation, [x, y, z])
    # single-axis cases against values worked out by hand
    np.testing.assert_allclose(
        RigidTransform.from_ssc([0, 0, 0, 0, 0, 90]).apply([1.0, 0, 0]), [0, 1, 0], atol=1e-15
    )
    np.testing.assert_allclose(
        RigidTransform.from_ssc([0, 0, 0, 90, 0, 0]).apply([0, 1.0, 0]), [0, 0, 1], atol=1e-15
    )
    np.testing.assert_allclose(
        RigidTransform.from_ssc([0, 0, 0, 0, 90, 0]).apply([0, 0, 1.0]), [1, 0, 0], atol=1e-15
    )


def test_quaternion_matches_rpy():
    half = np.deg2rad(30.0) / 2  # 30 degrees about z
    q = [0.0, 0.0, np.sin(half), np.cos(half)]
    np.testing.assert_allclose(rotation_from_quaternion(q), _rz(np.deg2rad(30.0)), atol=1e-15)
    np.testing.assert_allclose(rotation_from_quaternion([0, 0, 0, 1]), np.eye(3))
    # a slightly unnormalised hand-typed quaternion is accepted and normalised
    r = rotation_from_quaternion([0.0, 0.0, 0.2588, 0.9659])
    assert np.abs(r @ r.T - np.eye(3)).max() < 1e-12


@pytest.mark.parametrize("q", [[0, 0, 0, 2.0], [1.0, 2.0, 3.0], [np.nan, 0, 0, 1]])
def test_quaternion_rejects_bad_input(q):
    with pytest.raises(GeometryError):
        rotation_from_quaternion(q)


def test_non_orthonormal_rotation_is_rejected():
    with pytest.raises(GeometryError, match="orthonormal"):
        RigidTransform(np.diag([1.0, 1.0, 1.01]), np.zeros(3))
    with pytest.raises(GeometryError, match="orthonormal"):
        RigidTransform([[1.0, 0.1, 0], [0, 1, 0], [0, 0, 1]], np.zeros(3))


def test_reflection_is_rejected():
    with pytest.raises(GeometryError, match="det"):
        RigidTransform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))


@pytest.mark.parametrize(
    "build",
    [
        lambda: RigidTransform(np.eye(3), np.zeros(2)),
        lambda: RigidTransform(np.eye(2), np.zeros(3)),
        lambda: RigidTransform(np.eye(3), [0.0, np.inf, 0.0]),
        lambda: RigidTransform.from_matrix(np.eye(4) + np.diag([0, 0, 0, 1.0])),
        lambda: RigidTransform.from_matrix(np.eye(3)),
        lambda: RigidTransform.from_kitti_row(range(11)),
        lambda: RigidTransform.from_ssc([0, 0, 0, 0, 0]),
    ],
)
def test_malformed_input_is_rejected(build):
    with pytest.raises(GeometryError):
        build()


def test_transforms_are_immutable():
    t = _random_transform(9)
    with pytest.raises(ValueError):
        t.rotation[0, 0] = 2.0
