"""The lean rotation helpers (compiled when numba is installed) agree with the se3 reference."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from impedance_gym import se3
from impedance_gym import se3_scalar as rot

vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


@settings(max_examples=200, deadline=None)
@given(vectors, vectors)
def test_helpers_match_se3(a, b):
    for v in (a, b):
        r = se3.so3_exp(v)
        q = rot.quat_from_mat9(r.reshape(9))
        np.testing.assert_allclose(q, se3.quat_from_matrix(r), atol=1e-10)
        np.testing.assert_allclose(rot.mat9_from_quat(q, np.empty(9)).reshape(3, 3), r, atol=1e-10)
        if np.linalg.norm(v) < np.pi - 1e-6:
            np.testing.assert_allclose(rot.quat_to_rotvec(q), se3.so3_log(r), atol=1e-8)
            np.testing.assert_allclose(rot.quat_to_rotvec(-q), se3.so3_log(r), atol=1e-8)
        np.testing.assert_allclose(rot.mat9_from_quat(rot.rotvec_to_quat(v), np.empty(9)).reshape(3, 3), r, atol=1e-10)
    qa, qb = rot.rotvec_to_quat(a), rot.rotvec_to_quat(b)
    np.testing.assert_allclose(rot.quat_mul(qa, qb), se3.quat_mul(qa, qb), atol=1e-12)
    np.testing.assert_allclose(rot.quat_conj(qa), se3.quat_conj(qa), atol=0)
    clamped = rot.clamp_norm(a, 0.5)
    assert np.linalg.norm(clamped) <= 0.5 + 1e-12
    if np.linalg.norm(a) > 1e-9:
        np.testing.assert_allclose(clamped / np.linalg.norm(clamped), a / np.linalg.norm(a), atol=1e-12)
    if np.linalg.norm(a) <= 0.5:
        np.testing.assert_array_equal(clamped, a)
