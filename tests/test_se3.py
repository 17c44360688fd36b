"""Property and exact-case tests for impedance_gym.se3: rotations, transforms, dual quaternions, ScLERP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from impedance_gym import se3

PROP = settings(max_examples=60, deadline=None)
FEW = settings(max_examples=25, deadline=None)
PI = math.pi


# --------------------------------------------------------------------------------------------------
# helpers independent of the module under test


def close(a, b, tol: float) -> None:
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=0.0, atol=tol)


def same_quat(a, b, tol: float = 1e-12) -> None:
    """Equal as rotations: a == b or a == -b."""
    a, b = np.asarray(a), np.asarray(b)
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < tol, (a, b)


def expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 30-term Taylor series (reference for so3/se3 exp)."""
    norm = float(np.abs(A).sum())
    k = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    B = A / 2.0**k
    E = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for i in range(1, 30):
        term = term @ B / i
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


def twist_hat(xi: np.ndarray) -> np.ndarray:
    """4x4 matrix [[w_hat, v], [0, 0]] of a (v, w) twist; w_hat[:, i] = w x e_i, built without se3.skew."""
    M = np.zeros((4, 4))
    M[:3, :3] = np.cross(xi[3:], np.eye(3)).T
    M[:3, 3] = xi[:3]
    return M


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_angle(R: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))


# --------------------------------------------------------------------------------------------------
# strategies

# Gaussian samples by Box-Muller from two uniforms, so hypothesis can still shrink them.
_gauss_pair = st.tuples(st.floats(1e-12, 1.0), st.floats(0.0, 1.0)).map(
    lambda t: (
        math.sqrt(-2.0 * math.log(t[0])) * math.cos(2.0 * PI * t[1]),
        math.sqrt(-2.0 * math.log(t[0])) * math.sin(2.0 * PI * t[1]),
    )
)
gauss4 = st.tuples(_gauss_pair, _gauss_pair).map(lambda t: np.array([*t[0], *t[1]]))
gauss3 = st.tuples(_gauss_pair, _gauss_pair).map(lambda t: np.array([*t[0], t[1][0]]))

unit_axes = gauss3.filter(lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: v / np.linalg.norm(v))
# rotation angles in [0, pi], with extra weight on the hard ends: tiny angles and within 1e-6 of pi
angles = st.one_of(st.floats(0.0, PI), st.floats(PI - 1e-6, PI), st.floats(0.0, 1e-6))
signs = st.sampled_from([1.0, -1.0])

_gauss_quats = gauss4.filter(lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: v / np.linalg.norm(v))
_axis_angle_quats = st.builds(
    lambda u, a, s: s * np.concatenate(([math.cos(a / 2)], math.sin(a / 2) * u)), unit_axes, angles, signs
)
_special_quats = st.sampled_from(
    [
        np.array([1.0, 0.0, 0.0, 0.0]),
        np.array([-1.0, 0.0, 0.0, 0.0]),
        np.array([0.0, 1.0, 0.0, 0.0]),  # 180 degrees about x
        np.array([0.0, 0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 0.0, -1.0]),
        np.array([0.0, 1.0, 1.0, 1.0]) / math.sqrt(3.0),
        np.array([0.5, 0.5, 0.5, 0.5]),
    ]
)
unit_quats = st.one_of(_gauss_quats, _axis_angle_quats, _special_quats)
rotations = unit_quats.map(se3.quat_to_matrix)

translations = st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array)
transforms = st.builds(se3.make_transform, rotations, translations)

taus = st.floats(0.0, 1.0)
# Euler angles away from gimbal lock and away from the +-pi wrap of atan2
euler = st.tuples(
    st.floats(-PI + 1e-3, PI - 1e-3),
    st.floats(-PI / 2 + 0.05, PI / 2 - 0.05),
    st.floats(-PI + 1e-3, PI - 1e-3),
).map(np.array)
rates = st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array)


def rotvecs(max_angle: float = PI - 1e-10):
    """Rotation vectors with angle in [0, max_angle], tiny and near-max angles over-represented."""
    ang = st.one_of(st.floats(0.0, max_angle), st.floats(max_angle - 1e-6, max_angle), st.floats(0.0, 1e-6))
    return st.builds(lambda u, a: a * u, unit_axes, ang)


twists = st.builds(lambda v, w: np.concatenate((v, w)), translations, rotvecs())


def relative_angle(T0: np.ndarray, T1: np.ndarray) -> float:
    return rotation_angle(T0[:3, :3].T @ T1[:3, :3])


# --------------------------------------------------------------------------------------------------
# quaternions


@PROP
@given(gauss3, gauss3)
def test_skew_is_cross_product(a, b):
    close(se3.skew(a) @ b, np.cross(a, b), 1e-12)
    close(se3.skew(a), -se3.skew(a).T, 0.0)


def test_quat_mul_exact_units():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    close(se3.quat_mul(i, j), k, 0.0)
    close(se3.quat_mul(j, i), -k, 0.0)
    close(se3.quat_mul(j, k), i, 0.0)
    close(se3.quat_mul(k, i), j, 0.0)
    close(se3.quat_mul(i, i), [-1.0, 0.0, 0.0, 0.0], 0.0)


@PROP
@given(unit_quats, unit_quats, unit_quats)
def test_quat_mul_associative(a, b, c):
    close(se3.quat_mul(se3.quat_mul(a, b), c), se3.quat_mul(a, se3.quat_mul(b, c)), 1e-12)


@PROP
@given(unit_quats, unit_quats)
def test_quat_mul_is_matrix_homomorphism(q, p):
    close(se3.quat_to_matrix(se3.quat_mul(q, p)), se3.quat_to_matrix(q) @ se3.quat_to_matrix(p), 1e-12)


@PROP
@given(unit_quats)
def test_quat_conj_is_inverse(q):
    close(se3.quat_mul(q, se3.quat_conj(q)), [1.0, 0.0, 0.0, 0.0], 1e-12)
    close(se3.quat_to_matrix(se3.quat_conj(q)), se3.quat_to_matrix(q).T, 1e-12)


@PROP
@given(gauss4.filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_quat_normalize(v):
    q = se3.quat_normalize(v)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12
    close(q * np.linalg.norm(v), v, 1e-12)
    # quat_to_matrix does not need a unit input
    close(se3.quat_to_matrix(v), se3.quat_to_matrix(q), 1e-12)


def test_quat_normalize_rejects_zero():
    with pytest.raises(ValueError):
        se3.quat_normalize(np.zeros(4))


@PROP
@given(unit_quats)
def test_quat_matrix_round_trip_q_and_minus_q(q):
    R = se3.quat_to_matrix(q)
    close(R @ R.T, np.eye(3), 1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12
    close(se3.quat_to_matrix(-q), R, 0.0)
    for s in (1.0, -1.0):
        back = se3.quat_from_matrix(se3.quat_to_matrix(s * q))
        assert back[0] >= 0.0
        assert abs(np.linalg.norm(back) - 1.0) < 1e-14
        same_quat(back, q)
        if abs(q[0]) > 1e-9:  # sign is then determined: the w >= 0 representative
            close(back, np.sign(q[0]) * q, 1e-12)


@PROP
@given(rotations)
def test_matrix_quat_round_trip(R):
    close(se3.quat_to_matrix(se3.quat_from_matrix(R)), R, 1e-12)


@PROP
@given(unit_axes, st.floats(PI - 1e-6, PI))
def test_quat_from_matrix_near_half_turn(u, a):
    # The trace branch would compute w from sqrt(1 + tr) ~ 0; the axis must still come out to full precision.
    q = se3.quat_from_matrix(se3.so3_exp(a * u))
    assert q[0] >= 0.0
    expected = np.concatenate(([math.cos(a / 2)], math.sin(a / 2) * u))
    if a < PI - 1e-12:
        close(q, expected, 1e-12)
    else:  # w is rounding noise (~1e-16) there, so its sign, and with it the sign of q, is arbitrary
        same_quat(q, expected)


@PROP
@given(unit_axes, signs)
def test_half_turn_sign_is_canonical(u, s):
    # w == 0 exactly: the sign is fixed by the first non-zero vector component, whatever the input sign
    q = np.concatenate(([0.0], s * u))
    back = se3.quat_from_matrix(se3.quat_to_matrix(q))
    same_quat(back, q)
    nz = back[1:][np.abs(back[1:]) > 1e-12]
    assert back[0] > 0.0 or nz[0] > 0.0
    close(se3.quat_error(q, [1.0, 0.0, 0.0, 0.0]), se3.quat_error(-q, [1.0, 0.0, 0.0, 0.0]), 0.0)
    close(
        se3.dq_power(np.concatenate((q, np.zeros(4))), 0.5),
        se3.dq_power(np.concatenate((-q, np.zeros(4))), 0.5),
        0.0,
    )


def test_quat_to_matrix_exact():
    h = math.sqrt(0.5)
    close(se3.quat_to_matrix([h, 0.0, 0.0, h]), rot_z(PI / 2), 1e-15)
    close(se3.quat_from_matrix(np.diag([1.0, -1.0, -1.0])), [0.0, 1.0, 0.0, 0.0], 0.0)
    close(se3.quat_from_matrix(np.diag([-1.0, 1.0, -1.0])), [0.0, 0.0, 1.0, 0.0], 0.0)
    close(se3.quat_from_matrix(np.diag([-1.0, -1.0, 1.0])), [0.0, 0.0, 0.0, 1.0], 0.0)
    close(se3.quat_from_matrix(np.eye(3)), [1.0, 0.0, 0.0, 0.0], 0.0)


@PROP
@given(unit_axes, st.one_of(st.floats(1e-6, PI - 1e-9), st.floats(PI + 1e-9, 2 * PI - 1e-6)))
def test_axis_angle_round_trip(u, a):
    q = se3.quat_from_axis_angle(3.0 * u, a)  # axis need not be unit
    close(se3.quat_to_matrix(q), se3.so3_exp(a * u), 1e-12)
    axis, angle = se3.quat_to_axis_angle(q)
    assert 0.0 <= angle <= PI
    if a <= PI:
        close(axis, u, 1e-8)
        assert abs(angle - a) < 1e-12
    else:  # the shortest equivalent rotation: the other way round
        close(axis, -u, 1e-8)
        assert abs(angle - (2 * PI - a)) < 1e-12


def test_axis_angle_exact_and_errors():
    axis, angle = se3.quat_to_axis_angle([1.0, 0.0, 0.0, 0.0])
    assert angle == 0.0 and abs(np.linalg.norm(axis) - 1.0) < 1e-15
    # half turn: -y and +y are the same rotation; the canonical sign gives +y
    axis, angle = se3.quat_to_axis_angle([0.0, 0.0, -1.0, 0.0])
    close(axis, [0.0, 1.0, 0.0], 0.0)
    assert angle == PI
    with pytest.raises(ValueError):
        se3.quat_from_axis_angle([0.0, 0.0, 0.0], 1.0)


# --------------------------------------------------------------------------------------------------
# quat_error


@PROP
@given(unit_quats, signs)
def test_quat_error_zero_for_same_orientation(q, s):
    close(se3.quat_error(q, s * q), np.zeros(3), 1e-15)
    close(se3.quat_error(s * q, q), np.zeros(3), 1e-15)


@PROP
@given(unit_quats, unit_quats, signs, signs)
def test_quat_error_independent_of_quaternion_signs(qd, qe, s1, s2):
    close(se3.quat_error(s1 * qd, s2 * qe), se3.quat_error(qd, qe), 1e-15)


@PROP
@given(unit_quats, unit_quats)
def test_quat_error_is_siciliano_formula_with_shortest_sign(qd, qe):
    eta_d, eps_d, eta_e, eps_e = qd[0], qd[1:], qe[0], qe[1:]
    delta = eta_e * eps_d - eta_d * eps_e - np.cross(eps_d, eps_e)
    scalar = eta_d * eta_e + eps_d @ eps_e
    if scalar == 0.0:  # exact half turn: either direction, as long as it is one of the two
        e = se3.quat_error(qd, qe)
        assert min(np.abs(e - 2 * delta).max(), np.abs(e + 2 * delta).max()) < 1e-14
        return
    expected = 2.0 * delta if scalar > 0 else -2.0 * delta
    close(se3.quat_error(qd, qe), expected, 1e-14)
    close(se3.quat_error(qe, qd), -se3.quat_error(qd, qe), 1e-14)


@PROP
@given(rotations, rotations)
def test_quat_error_is_two_sin_half_angle_about_world_axis(Rd, Re):
    r = se3.so3_log(Rd @ Re.T)
    theta = np.linalg.norm(r)
    assume(theta < PI - 1e-6)  # at pi both directions are valid
    expected = 2.0 * math.sin(theta / 2) * r / theta if theta > 0 else np.zeros(3)
    e = se3.quat_error(se3.quat_from_matrix(Rd), se3.quat_from_matrix(Re))
    close(e, expected, 1e-9)


@PROP
@given(rotations, rotvecs(1e-3))
def test_quat_error_small_angle_is_world_rotation_vector(Re, delta):
    # desired = current rotated by a small world-frame rotation delta: the error must be delta (per radian)
    Rd = se3.so3_exp(delta) @ Re
    e = se3.quat_error(se3.quat_from_matrix(Rd), se3.quat_from_matrix(Re))
    close(e, delta, 1e-10)  # 2 sin(t/2) - t < t^3/24 ~ 4e-11


def test_quat_error_exact():
    h = math.sqrt(0.5)
    close(se3.quat_error([h, 0.0, 0.0, h], [1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, 2 * h], 1e-15)
    close(se3.quat_error([1.0, 0.0, 0.0, 0.0], [h, 0.0, 0.0, h]), [0.0, 0.0, -2 * h], 1e-15)


# --------------------------------------------------------------------------------------------------
# Euler angles and the analytic Jacobian


@PROP
@given(euler)
def test_euler_matrix_is_zyx_product(phi):
    close(se3.matrix_from_euler_zyx(phi), rot_z(phi[0]) @ rot_y(phi[1]) @ rot_x(phi[2]), 1e-15)


@PROP
@given(euler)
def test_euler_round_trip(phi):
    close(se3.euler_zyx_from_matrix(se3.matrix_from_euler_zyx(phi)), phi, 1e-12)


@PROP
@given(rotations)
def test_matrix_euler_round_trip(R):
    phi = se3.euler_zyx_from_matrix(R)
    assume(abs(math.cos(phi[1])) > 1e-6)
    assert -PI / 2 <= phi[1] <= PI / 2
    close(se3.matrix_from_euler_zyx(phi), R, 1e-9)


@PROP
@given(st.floats(-PI, PI), st.floats(1e-9, 1e-5), signs, st.floats(-PI, PI))
def test_euler_near_gimbal_lock(pz, gap, s, px):
    # phi_y is still well conditioned next to +-pi/2 (phi_z and phi_x individually are not)
    phi = np.array([pz, s * (PI / 2 - gap), px])
    R = se3.matrix_from_euler_zyx(phi)
    back = se3.euler_zyx_from_matrix(R)
    assert abs(back[1] - phi[1]) < 1e-12
    close(se3.matrix_from_euler_zyx(back), R, 1e-9)


def omega_from_rotation_path(R_of_t, h: float = 1e-6) -> np.ndarray:
    """World-frame angular velocity at t = 0 from omega_hat = R_dot R^T by central differences."""
    W = (R_of_t(h) - R_of_t(-h)) / (2 * h) @ R_of_t(0.0).T
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@PROP
@given(euler, rates)
def test_euler_rate_matrix_against_finite_differences(phi, phi_dot):
    omega = omega_from_rotation_path(lambda t: se3.matrix_from_euler_zyx(phi + t * phi_dot))
    close(se3.euler_zyx_rate_matrix(phi) @ phi_dot, omega, 1e-8)


@PROP
@given(euler)
def test_euler_rate_matrix_inverse(phi):
    E = se3.euler_zyx_rate_matrix(phi)
    Einv = se3.euler_zyx_rate_matrix_inv(phi)
    scale = 1.0 / math.cos(phi[1]) ** 2
    close(Einv @ E, np.eye(3), 1e-12 * scale)
    close(Einv, np.linalg.inv(E), 1e-10 * scale)


@PROP
@given(euler, rates)
def test_euler_rate_matrix_inv_dot_against_finite_differences(phi, phi_dot):
    h = 1e-6
    f = se3.euler_zyx_rate_matrix_inv
    fd = (f(phi + h * phi_dot) - f(phi - h * phi_dot)) / (2 * h)
    scale = 1.0 / math.cos(phi[1]) ** 3
    close(se3.euler_zyx_rate_matrix_inv_dot(phi, phi_dot), fd, 1e-7 * scale)


@PROP
@given(euler, rates, translations)
def test_analytic_jacobian_map_gives_euler_rates(phi, phi_dot, p_dot):
    # a geometric velocity (point velocity, world angular velocity) produced by known Euler-angle rates
    omega = omega_from_rotation_path(lambda t: se3.matrix_from_euler_zyx(phi + t * phi_dot))
    A = se3.analytic_jacobian_map(phi)
    close(A @ np.concatenate((p_dot, omega)), np.concatenate((p_dot, phi_dot)), 1e-7 / math.cos(phi[1]) ** 2)
    close(A[:3], np.eye(6)[:3], 0.0)
    close(A[3:, :3], np.zeros((3, 3)), 0.0)


@PROP
@given(euler, rates)
def test_analytic_jacobian_map_dot_against_finite_differences(phi, phi_dot):
    h = 1e-6
    f = se3.analytic_jacobian_map
    fd = (f(phi + h * phi_dot) - f(phi - h * phi_dot)) / (2 * h)
    close(se3.analytic_jacobian_map_dot(phi, phi_dot), fd, 1e-7 / math.cos(phi[1]) ** 3)


def test_gimbal_lock_raises():
    phi = np.array([0.3, PI / 2, -0.2])
    for f in (se3.euler_zyx_rate_matrix_inv, se3.analytic_jacobian_map):
        with pytest.raises(se3.GimbalLockError):
            f(phi)
    with pytest.raises(ValueError):  # GimbalLockError is a ValueError
        se3.euler_zyx_rate_matrix_inv_dot(phi, np.ones(3))
    # E itself is fine there, just singular
    assert abs(np.linalg.det(se3.euler_zyx_rate_matrix(phi))) < 1e-15


def test_euler_exact():
    close(se3.euler_zyx_from_matrix(rot_z(0.5)), [0.5, 0.0, 0.0], 1e-15)
    close(se3.euler_zyx_from_matrix(rot_y(-0.4)), [0.0, -0.4, 0.0], 1e-15)
    close(se3.euler_zyx_from_matrix(rot_x(1.1)), [0.0, 0.0, 1.1], 1e-15)
    close(se3.euler_zyx_rate_matrix(np.zeros(3)), [[0, 0, 1], [0, 1, 0], [1, 0, 0]], 0.0)


# --------------------------------------------------------------------------------------------------
# SO(3) / SE(3)


@PROP
@given(st.builds(lambda u, a: a * u, unit_axes, st.floats(0.0, 3 * PI)))
def test_so3_exp_matches_matrix_exponential(w):
    R = se3.so3_exp(w)
    close(R, expm(se3.skew(w)), 1e-12)
    close(R @ R.T, np.eye(3), 1e-12)


# angles that straddle the switch between Taylor series and closed forms (1e-2 rad)
series_angles = st.floats(1e-4, 3e-2)


@PROP
@given(unit_axes, series_angles, translations)
def test_exp_log_accurate_around_series_switch(u, a, v):
    w = a * u
    close(se3.so3_exp(w), expm(se3.skew(w)), 1e-15)
    xi = np.concatenate((v, w))
    T = se3.se3_exp(xi)
    close(T, expm(twist_hat(xi)), 1e-14)
    close(se3.se3_log(T), xi, 1e-13)


@PROP
@given(rotvecs())
def test_so3_log_exp_round_trip(w):
    # angles up to pi - 1e-10 (within 1e-6 of pi over-represented) and down to tiny angles
    back = se3.so3_log(se3.so3_exp(w))
    close(back, w, 1e-9 * max(np.linalg.norm(w), 1e-300) + 1e-300)


@PROP
@given(rotations)
def test_so3_exp_log_round_trip(R):
    w = se3.so3_log(R)
    assert np.linalg.norm(w) <= PI + 1e-12
    close(se3.so3_exp(w), R, 1e-12)


def test_so3_exact():
    close(se3.so3_exp([0.0, 0.0, PI / 2]), rot_z(PI / 2), 1e-15)
    close(se3.so3_log(np.eye(3)), np.zeros(3), 0.0)
    w = se3.so3_log(np.diag([1.0, -1.0, -1.0]))
    close(np.abs(w), [PI, 0.0, 0.0], 1e-15)
    w = se3.so3_log(rot_x(PI - 1e-7))
    close(w, [PI - 1e-7, 0.0, 0.0], 1e-14)
    w = se3.so3_log(se3.so3_exp([1e-12, -2e-12, 3e-12]))
    close(w, [1e-12, -2e-12, 3e-12], 1e-26)


@PROP
@given(st.builds(lambda v, u, a: np.concatenate((v, a * u)), translations, unit_axes, st.floats(0.0, 3 * PI)))
def test_se3_exp_matches_matrix_exponential(xi):
    close(se3.se3_exp(xi), expm(twist_hat(xi)), 1e-11)


@PROP
@given(translations, unit_axes, st.floats(1e-3, 3.0))
def test_se3_exp_matches_thesis_eq_2_1(v, w, theta):
    # exp(xi_hat theta) = [[e^(w_hat theta), (I - e^(w_hat theta))(w x v) + w w^T v theta], [0, 1]], |w| = 1
    R = se3.so3_exp(theta * w)
    p = (np.eye(3) - R) @ np.cross(w, v) + w * (w @ v) * theta
    close(se3.se3_exp(theta * np.concatenate((v, w))), se3.make_transform(R, p), 1e-12)


def test_se3_exp_pure_translation_thesis_eq_2_2():
    close(se3.se3_exp([0.1, -0.2, 0.3, 0, 0, 0]), se3.make_transform(np.eye(3), [0.1, -0.2, 0.3]), 0.0)


@PROP
@given(twists)
def test_se3_log_exp_round_trip(xi):
    close(se3.se3_log(se3.se3_exp(xi)), xi, 1e-9)


@PROP
@given(transforms)
def test_se3_exp_log_round_trip(T):
    close(se3.se3_exp(se3.se3_log(T)), T, 1e-12)


@PROP
@given(translations, rotvecs(1e-6))
def test_se3_round_trip_tiny_rotation(v, w):
    xi = np.concatenate((v, w))
    back = se3.se3_log(se3.se3_exp(xi))
    close(back[3:], w, 1e-9 * np.linalg.norm(w) + 1e-300)
    close(back[:3], v, 1e-12)


@PROP
@given(transforms)
def test_transform_inv(T):
    close(T @ se3.transform_inv(T), np.eye(4), 1e-12)
    close(se3.transform_inv(T), np.linalg.inv(T), 1e-12)


@PROP
@given(transforms, transforms)
def test_adjoint_homomorphism(T1, T2):
    close(se3.adjoint(T1 @ T2), se3.adjoint(T1) @ se3.adjoint(T2), 1e-12)


@PROP
@given(transforms)
def test_adjoint_of_inverse(T):
    Ad_inv = se3.adjoint(se3.transform_inv(T))
    close(Ad_inv, np.linalg.inv(se3.adjoint(T)), 1e-11)
    R, p = T[:3, :3], T[:3, 3]
    thesis = np.block([[R.T, -R.T @ se3.skew(p)], [np.zeros((3, 3)), R.T]])  # eq. 2.8
    close(Ad_inv, thesis, 1e-12)


@PROP
@given(transforms, twists)
def test_adjoint_maps_twists_by_conjugation(T, xi):
    close(T @ se3.se3_exp(xi) @ se3.transform_inv(T), se3.se3_exp(se3.adjoint(T) @ xi), 1e-10)


def test_shape_validation():
    with pytest.raises(ValueError, match="shape"):
        se3.skew([1.0, 2.0])
    with pytest.raises(ValueError, match="shape"):
        se3.make_transform(np.eye(3), [0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        se3.se3_exp(np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        se3.sclerp(np.eye(3), np.eye(4), 0.5)
    with pytest.raises(ValueError, match="shape"):
        se3.dq_mul(np.zeros(4), np.zeros(8))
    with pytest.raises(ValueError, match="shape"):
        se3.quat_from_matrix(np.eye(4))


# --------------------------------------------------------------------------------------------------
# dual quaternions


def assert_unit_dq(dq, tol: float = 1e-12) -> None:
    assert abs(np.linalg.norm(dq[:4]) - 1.0) < tol
    assert abs(dq[:4] @ dq[4:]) < tol


@PROP
@given(transforms)
def test_dq_round_trip(T):
    dq = se3.dq_from_transform(T)
    assert_unit_dq(dq)
    assert dq[0] >= 0.0
    close(se3.dq_to_transform(dq), T, 1e-12)
    close(se3.dq_to_transform(-dq), T, 1e-12)


@PROP
@given(transforms, st.floats(0.1, 10.0), signs)
def test_dq_to_transform_ignores_uniform_scale(T, scale, s):
    close(se3.dq_to_transform(s * scale * se3.dq_from_transform(T)), T, 1e-12)


def test_dq_pure_translation_matches_thesis():
    # A_r = (1, 0), A_d = (0, d/2 v)
    dq = se3.dq_from_transform(se3.make_transform(np.eye(3), [0.0, 0.6, 0.0]))
    close(dq, [1, 0, 0, 0, 0, 0, 0.3, 0], 0.0)


@PROP
@given(transforms, transforms)
def test_dq_mul_matches_matrix_product(T1, T2):
    c = se3.dq_mul(se3.dq_from_transform(T1), se3.dq_from_transform(T2))
    assert_unit_dq(c)
    close(se3.dq_to_transform(c), T1 @ T2, 1e-12)


@PROP
@given(transforms)
def test_dq_conj_is_inverse(T):
    a = se3.dq_from_transform(T)
    close(se3.dq_mul(a, se3.dq_conj(a)), np.eye(8)[0], 1e-12)
    close(se3.dq_to_transform(se3.dq_conj(a)), se3.transform_inv(T), 1e-12)


@PROP
@given(transforms, st.floats(0.1, 10.0), st.floats(-1.0, 1.0), signs)
def test_dq_normalize_restores_unit_dq(T, scale, drift, s):
    a = se3.dq_from_transform(T)
    bad = s * scale * np.concatenate((a[:4], a[4:] + drift * a[:4]))
    fixed = se3.dq_normalize(bad)
    assert_unit_dq(fixed)
    close(s * fixed, a, 1e-12)


@PROP
@given(transforms)
def test_dq_power_identity_and_one(T):
    a = se3.dq_from_transform(T)  # w >= 0 already, so A^1 must reproduce it exactly (not just up to sign)
    close(se3.dq_power(a, 1.0), a, 1e-12)
    close(se3.dq_to_transform(se3.dq_power(-a, 1.0)), T, 1e-12)
    close(se3.dq_power(a, 0.0), np.eye(8)[0], 1e-15)


@PROP
@given(transforms, st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_dq_power_adds_exponents(T, s, t):
    a = se3.dq_from_transform(T)
    lhs = se3.dq_mul(se3.dq_power(a, s), se3.dq_power(a, t))
    rhs = se3.dq_power(a, s + t)
    assert_unit_dq(lhs, 1e-11)
    assert_unit_dq(rhs)
    close(lhs, rhs, 1e-11)


@PROP
@given(transforms, st.one_of(st.floats(0.1, 1.0), st.floats(-1.0, -0.1)))
def test_dq_power_inverse_exponent(T, t):
    a = se3.dq_from_transform(T)
    assume(relative_angle(np.eye(4), T) < PI - 1e-9)  # at exactly pi, +-axis is a tie and -1 may flip it
    close(se3.dq_to_transform(se3.dq_power(se3.dq_power(a, t), 1.0 / t)), T, 1e-10)


@PROP
@given(transforms, st.floats(0.5, 2.0), st.floats(-0.1, 0.1), taus)
def test_dq_power_normalizes_drifted_input(T, scale, drift, tau):
    a = se3.dq_from_transform(T)
    drifted = scale * np.concatenate((a[:4], a[4:] + drift * a[:4]))
    out = se3.dq_power(drifted, tau)
    assert_unit_dq(out)
    close(out, se3.dq_power(a, tau), 1e-12)


@PROP
@given(transforms, taus)
def test_dq_power_matches_se3_exp_log(T, tau):
    assume(relative_angle(np.eye(4), T) < PI - 1e-9)
    close(
        se3.dq_to_transform(se3.dq_power(se3.dq_from_transform(T), tau)),
        se3.se3_exp(tau * se3.se3_log(T)),
        1e-10,
    )


@PROP
@given(translations, unit_axes, st.floats(1e-10, 1e-3), st.floats(-1.5, 1.5))
def test_dq_power_tiny_rotations_blend_into_translation(v, u, angle, tau):
    # crosses the series / closed-form switch of dq_power (sin(theta/2) = 1e-4)
    T = se3.se3_exp(np.concatenate((v, angle * u)))
    got = se3.dq_to_transform(se3.dq_power(se3.dq_from_transform(T), tau))
    close(got, se3.se3_exp(tau * np.concatenate((v, angle * u))), 1e-12)


@PROP
@given(translations, taus)
def test_dq_power_pure_translation(p, tau):
    a = se3.dq_from_transform(se3.make_transform(np.eye(3), p))
    close(se3.dq_power(a, tau), np.concatenate(([1.0, 0, 0, 0, 0], 0.5 * tau * p)), 1e-15)


@PROP
@given(transforms, st.floats(-2.0, 2.0))
def test_dq_power_matches_thesis_screw_formula(T, tau):
    # literal thesis case-1 formula from the screw parameters, valid away from theta = 0
    a = se3.dq_from_transform(T)
    theta, d, u, m = se3.dq_screw_parameters(a)
    assume(theta > 1e-3)
    h = tau * theta / 2
    real = np.concatenate(([math.cos(h)], u * math.sin(h)))
    dual = np.concatenate(([-0.5 * tau * d * math.sin(h)], m * math.sin(h) + 0.5 * tau * d * u * math.cos(h)))
    expected = np.concatenate((real, dual))
    close(se3.dq_power(a, tau), expected, 1e-10)


@PROP
@given(transforms)
def test_dq_screw_parameters_rebuild_transform(T):
    theta, d, u, m = se3.dq_screw_parameters(se3.dq_from_transform(T))
    assert 0.0 <= theta <= PI
    assert abs(np.linalg.norm(u) - 1.0) < 1e-9
    assume(theta > 1e-6)
    c = np.cross(u, m)  # the point of the axis closest to the origin, since m = c x u with c . u = 0
    R = se3.so3_exp(theta * u)
    close(se3.make_transform(R, (np.eye(3) - R) @ c + d * u), T, 1e-9)


def test_dq_screw_parameters_hinge_and_translation():
    c = np.array([0.3, -0.5, 0.0])
    R = rot_z(1.2)
    theta, d, u, m = se3.dq_screw_parameters(se3.dq_from_transform(se3.make_transform(R, c - R @ c)))
    assert abs(theta - 1.2) < 1e-14 and abs(d) < 1e-14
    close(u, [0, 0, 1], 1e-14)
    close(m, np.cross(c, u), 1e-14)
    shift = se3.make_transform(np.eye(3), [0, 0, -0.4])
    theta, d, u, m = se3.dq_screw_parameters(se3.dq_from_transform(shift))
    assert theta == 0.0 and abs(d - 0.4) < 1e-15
    close(u, [0, 0, -1], 1e-15)
    close(m, np.zeros(3), 0.0)


# --------------------------------------------------------------------------------------------------
# ScLERP


@PROP
@given(transforms, transforms)
def test_sclerp_endpoints(T0, T1):
    close(se3.sclerp(T0, T1, 0.0), T0, 1e-9)
    close(se3.sclerp(T0, T1, 1.0), T1, 1e-9)


@PROP
@given(transforms, transforms, taus)
def test_sclerp_matches_exponential_coordinates(T0, T1, tau):
    assume(relative_angle(T0, T1) < PI - 1e-9)  # exactly pi: two equally short screws
    expected = T0 @ se3.se3_exp(tau * se3.se3_log(se3.transform_inv(T0) @ T1))
    C = se3.sclerp(T0, T1, tau)
    close(C, expected, 1e-9)
    close(C[:3, :3] @ C[:3, :3].T, np.eye(3), 1e-12)
    close(C[3], [0, 0, 0, 1], 0.0)


@PROP
@given(transforms, transforms, taus, signs, signs)
def test_sclerp_independent_of_quaternion_signs(T0, T1, tau, s0, s1):
    # no exclusion of half turns: the tie w == 0 is broken independently of the signs as well
    a, b = s0 * se3.dq_from_transform(T0), s1 * se3.dq_from_transform(T1)
    c = se3.dq_mul(a, se3.dq_power(se3.dq_mul(se3.dq_conj(a), b), tau))  # Algorithm 1 with flipped signs
    close(se3.dq_to_transform(c), se3.sclerp(T0, T1, tau), 1e-9)


@FEW
@given(transforms, transforms, st.integers(3, 12))
def test_sclerp_path_has_constant_screw(T0, T1, n):
    assume(relative_angle(T0, T1) < PI - 1e-9)
    path = se3.sclerp_path(T0, T1, n)
    assert path.shape == (n, 4, 4)
    close(path[0], T0, 1e-9)
    close(path[-1], T1, 1e-9)
    step = se3.se3_log(se3.transform_inv(T0) @ T1) / (n - 1)
    world_step = path[1] @ se3.transform_inv(path[0])
    for i in range(n - 1):
        close(se3.se3_log(se3.transform_inv(path[i]) @ path[i + 1]), step, 1e-9)  # same relative screw
        close(path[i + 1] @ se3.transform_inv(path[i]), world_step, 1e-9)  # same world-frame screw axis
        close(path[i], se3.sclerp(T0, T1, i / (n - 1)), 1e-12)


@PROP
@given(transforms, translations, taus)
def test_sclerp_pure_translation_is_straight_line(T0, delta, tau):
    T1 = T0.copy()
    T1[:3, 3] += delta
    C = se3.sclerp(T0, T1, tau)
    close(C[:3, :3], T0[:3, :3], 1e-12)
    close(C[:3, 3], T0[:3, 3] + tau * delta, 1e-12)


@FEW
@given(transforms, translations, st.floats(0.01, PI - 1e-6), st.integers(3, 10))
def test_sclerp_door_hinge_stays_on_arc(T0, c, theta, n):
    # T1 = rotation by theta about the vertical axis through c, applied to T0 (a door swinging on its hinge)
    Rz = rot_z(theta)
    T1 = se3.make_transform(Rz, c - Rz @ c) @ T0
    path = se3.sclerp_path(T0, T1, n)
    r0 = T0[:3, 3] - c
    radius = math.hypot(r0[0], r0[1])
    for i, C in enumerate(path):
        tau = i / (n - 1)
        r = C[:3, 3] - c
        assert abs(math.hypot(r[0], r[1]) - radius) < 1e-9  # constant distance from the axis
        assert abs(r[2] - r0[2]) < 1e-9  # constant height along the axis
        close(r, rot_z(tau * theta) @ r0, 1e-9)  # on the arc, at the swept angle tau * theta
        close(C[:3, :3], rot_z(tau * theta) @ T0[:3, :3], 1e-9)  # the door turns rigidly with it


@PROP
@given(transforms, st.integers(2, 6))
def test_sclerp_identity_relative_motion(T, n):
    for C in se3.sclerp_path(T, T, n):
        close(C, T, 1e-12)


@PROP
@given(transforms, unit_axes, st.floats(PI - 1e-6, PI - 1e-9), translations, taus)
def test_sclerp_relative_rotation_near_pi(T0, u, angle, p, tau):
    T1 = T0 @ se3.make_transform(se3.so3_exp(angle * u), p)
    C = se3.sclerp(T0, T1, tau)
    rel = se3.transform_inv(T0) @ C
    close(rel[:3, :3], se3.so3_exp(tau * angle * u), 1e-9)  # turns the short way, about +u
    close(C, T0 @ se3.se3_exp(tau * se3.se3_log(se3.transform_inv(T0) @ T1)), 1e-9)


def test_sclerp_tau_validation():
    T0, T1 = np.eye(4), se3.se3_exp([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    for bad in (-0.1, 1.1, -1e-9, 1 + 1e-9, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="tau"):
            se3.sclerp(T0, T1, bad)
    # tiny float slop is accepted and clipped
    close(se3.sclerp(T0, T1, 1.0 + 1e-13), T1, 1e-12)
    close(se3.sclerp(T0, T1, -1e-13), T0, 1e-12)


def test_sclerp_path_validation():
    T0, T1 = np.eye(4), se3.se3_exp([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    for bad in (1, 0, -3, 2.5):
        with pytest.raises(ValueError, match="n must be"):
            se3.sclerp_path(T0, T1, bad)
    path = se3.sclerp_path(T0, T1, np.int64(2))
    assert path.shape == (2, 4, 4)
    close(path[0], T0, 1e-12)
    close(path[1], T1, 1e-12)


def test_sclerp_midpoint_exact():
    # quarter turn about z through the origin plus 1 m along z: the midpoint is an eighth turn and 0.5 m up
    T1 = se3.make_transform(rot_z(PI / 2), [0.0, 0.0, 1.0])
    close(se3.sclerp(np.eye(4), T1, 0.5), se3.make_transform(rot_z(PI / 4), [0.0, 0.0, 0.5]), 1e-15)
