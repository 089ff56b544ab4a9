"""The one quaternion product (animata/quaternion.py) against MuJoCo's, and rotation composition."""
import mujoco
import numpy as np

from animata.quaternion import quat_mul, quat_rotate


def _unit(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_the_product_is_mujocos_and_composes_rotations():
    rng = np.random.default_rng(0)
    a, b, v = _unit(rng, 50), _unit(rng, 50), rng.normal(size=(50, 3))
    ab = quat_mul(a, b)  # broadcasting over the 50
    for i in range(50):
        ref = np.zeros(4)
        mujoco.mju_mulQuat(ref, a[i], b[i])
        np.testing.assert_allclose(ab[i], ref, rtol=0, atol=1e-15)
        assert np.array_equal(quat_mul(a[i], b[i]), ab[i])  # one pair gives the same bits as the batch
    np.testing.assert_allclose(quat_rotate(ab, v), quat_rotate(a, quat_rotate(b, v)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quat_rotate(a, v), axis=1), np.linalg.norm(v, axis=1), rtol=1e-12)


def test_a_yaw_turns_the_x_axis_in_the_ground_plane():
    from animata.world.builder import yaw_quat
    q = quat_mul(yaw_quat(30.0), yaw_quat(60.0))
    np.testing.assert_allclose(quat_rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)
