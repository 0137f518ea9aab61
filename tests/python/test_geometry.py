"""Geometric primitives (paper Sec. 3.1.3-3.1.5, 3.1.9) against analytic constructions and scipy.

Plane and circle fits are checked on points generated from a known plane / circle, the line
constellation on lines built around a known common normal (and against numpy's least squares),
and Kabsch against scipy's Rotation.align_vectors. Every bad input must raise ValueError.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import rtsceres._core as core

# Noise-free data is reproduced to round-off: a few ulps times the conditioning of the problem
# (point offset / spread <= ~10, circle arcs >= 10 deg), so 1e-12 relative to the problem's
# scale is tight but safe. The C++ tests use the same bound.
EXACT = 1e-12
# Two independent solvers (SVD vs scipy's) of a well-conditioned problem agree to ~1e-14.
REFERENCE = 1e-10

seeds = st.integers(0, 2**32 - 1)
log_scales = st.floats(-3.0, 3.0)  # 10**x: 1e-3 .. 1e3


def rotation(seed):
    return Rotation.random(random_state=seed).as_matrix()


def circle_points(frame, center, radius, start, arc, n):
    """Points c + r (cos a e1 + sin a e2), a increasing: right-handed about e3 = frame[:, 2]."""
    a = start + arc * np.arange(n) / (n - 1)
    return center + radius * (np.cos(a)[:, None] * frame[:, 0] + np.sin(a)[:, None] * frame[:, 1])


# ---------------------------------------------------------------------------------------------
# Plane fit (eq. 13-21)


@given(seed=seeds, log_extent=log_scales, n=st.integers(3, 60))
@settings(derandomize=True, max_examples=200)
def test_plane_recovers_known_normal(seed, log_extent, n):
    rng = np.random.default_rng(seed)
    frame, extent = rotation(seed), 10.0**log_extent
    origin = extent * rng.uniform(-3, 3, 3)
    local = np.column_stack([rng.uniform(-extent, extent, (n, 2)), np.zeros(n)])
    points = origin + local @ frame.T
    fit = core.fit_plane(points)
    assert np.linalg.norm(np.cross(fit.normal, frame[:, 2])) < EXACT * 10
    assert fit.basis.shape == (3, 3) and fit.normal.shape == (3,) and fit.centroid.shape == (3,)
    np.testing.assert_allclose(fit.basis.T @ fit.basis, np.eye(3), atol=1e-14)
    assert np.linalg.det(fit.basis) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_array_equal(fit.basis[:, 2], fit.normal)
    np.testing.assert_allclose(fit.centroid, points.mean(axis=0), atol=EXACT * extent)
    assert fit.scale == pytest.approx(np.abs(points - points.mean(axis=0)).max(), rel=1e-15)
    assert fit.rms_distance < EXACT * extent * 10


def test_plane_matches_numpy_svd_on_noisy_points():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(50, 3)) * [3.0, 1.0, 0.1] @ rotation(3).T + [1.0, 2.0, 3.0]
    fit = core.fit_plane(points)
    centred = points - points.mean(axis=0)
    normal = np.linalg.svd(centred)[2][-1]  # independent: right singular vector of the N x 3 matrix
    assert abs(fit.normal @ normal) == pytest.approx(1.0, abs=1e-14)
    assert fit.rms_distance == pytest.approx(np.sqrt(np.mean((centred @ normal) ** 2)), rel=1e-12)


def test_plane_basis_is_proper_for_mirrored_inputs():
    rng = np.random.default_rng(11)
    points = rng.uniform(-1, 1, (10, 3)) * [1, 1, 0] @ rotation(11).T
    for mirror in np.diag([-1.0, 1.0, 1.0]), np.diag([1.0, -1.0, 1.0]), np.diag([1.0, 1.0, -1.0]):
        fit = core.fit_plane(points @ mirror)
        assert np.linalg.det(fit.basis) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_array_equal(fit.basis[:, 2], fit.normal)


def test_point_sets_in_any_memory_layout():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(20, 3))
    expected = core.fit_circle_3d(points[::2].copy())
    for view in points[::2], np.asfortranarray(points[::2]), points[::2].astype(np.float32):
        got = core.fit_circle_3d(view)  # strided, column-major and float32 input are converted
        rtol = 1e-5 if view.dtype == np.float32 else 0.0
        np.testing.assert_allclose(got.center, expected.center, rtol=rtol, atol=rtol)
    np.testing.assert_array_equal(core.kabsch(np.asfortranarray(points), points[:, ::-1][:, ::-1]),
                                  core.kabsch(points, points))


def test_plane_fit_accepts_lists_and_integers():
    fit = core.fit_plane([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    assert abs(fit.normal[2]) == pytest.approx(1.0)
    assert isinstance(fit.scale, float) and isinstance(fit.rms_distance, float)


# ---------------------------------------------------------------------------------------------
# Circle fits (eq. 22-30)


@given(seed=seeds, log_radius=log_scales, arc_deg=st.floats(10.0, 360.0), n=st.integers(3, 60))
@settings(derandomize=True, max_examples=300)
def test_circle_2d_reproduces_analytic_circle(seed, log_radius, arc_deg, n):
    rng = np.random.default_rng(seed)
    radius = 10.0**log_radius
    center = radius * rng.uniform(-10, 10, 2)
    arc = math.radians(arc_deg) * (n - 1) / n  # never repeat the first point on a full circle
    a = rng.uniform(0, 2 * np.pi) + arc * np.arange(n) / (n - 1)
    points = center + radius * np.column_stack([np.cos(a), np.sin(a)])
    circle = core.fit_circle_2d(points)
    scale = max(radius, np.linalg.norm(center))
    assert circle.center.shape == (2,)
    assert np.linalg.norm(circle.center - center) < EXACT * scale
    assert abs(circle.radius - radius) < EXACT * scale


@given(seed=seeds, log_radius=log_scales, arc_deg=st.floats(10.0, 359.0), n=st.integers(3, 60))
@settings(derandomize=True, max_examples=300)
def test_circle_3d_reproduces_analytic_circle(seed, log_radius, arc_deg, n):
    rng = np.random.default_rng(seed)
    frame, radius = rotation(seed), 10.0**log_radius
    center = radius * rng.uniform(-5, 5, 3)
    points = circle_points(frame, center, radius, rng.uniform(0, 2 * np.pi), math.radians(arc_deg), n)
    circle = core.fit_circle_3d(points)
    scale = max(radius, np.linalg.norm(center))
    assert np.linalg.norm(circle.center - center) < EXACT * scale
    assert abs(circle.radius - radius) < EXACT * scale
    assert np.linalg.norm(np.cross(circle.normal, frame[:, 2])) < EXACT * scale / radius
    assert circle.rms_residual < EXACT * scale


@pytest.mark.parametrize("arc_deg", [89.0, 45.0, 20.0, 10.0])
@pytest.mark.parametrize("radius", [1e-3, 1.0, 1e3])
def test_short_arcs(arc_deg, radius):
    frame = rotation(7)
    center = np.array([0.3, -0.2, 0.5]) * radius
    circle = core.fit_circle_3d(circle_points(frame, center, radius, 1.0, math.radians(arc_deg), 8))
    assert np.linalg.norm(circle.center - center) < EXACT * radius
    assert circle.radius == pytest.approx(radius, rel=EXACT)


def test_rms_residual_flags_non_circular_trajectory():
    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ellipse = np.column_stack([np.cos(a), 0.5 * np.sin(a), np.zeros_like(a)])
    assert core.fit_circle_3d(ellipse).rms_residual > 0.1


def test_oriented_circle_follows_recording_order():
    for seed in range(20):
        frame = rotation(seed)
        points = circle_points(frame, np.array([1.0, 2.0, 3.0]), 0.7, 0.2 * seed, 1.5, 15)
        np.testing.assert_allclose(core.oriented_circle_3d(points).normal, frame[:, 2], atol=EXACT)
        np.testing.assert_allclose(core.oriented_circle_3d(points[::-1]).normal, -frame[:, 2], atol=EXACT)


@given(seed=seeds, a1=st.floats(0, 2 * np.pi), step=st.floats(1e-3, np.pi - 1e-3), flip=st.booleans())
@settings(derandomize=True, max_examples=200)
def test_correct_normal_sign_gives_positive_rotation(seed, a1, step, flip):
    frame = rotation(seed)
    n, c = frame[:, 2], np.array([0.5, -1.0, 2.0])
    x1, x2 = circle_points(frame, c, 2.0, a1, step, 2)
    given_normal = -n if flip else n
    np.testing.assert_array_equal(core.correct_normal_sign(normal=given_normal, center=c, x1=x1, x2=x2), n)


def test_correct_normal_sign_more_than_pi_apart_goes_the_short_way():
    # Footnote 6: +200 deg cannot be told from -160 deg.
    x2 = [math.cos(math.radians(200)), math.sin(math.radians(200)), 0.0]
    np.testing.assert_array_equal(core.correct_normal_sign([0, 0, 1], [0, 0, 0], [1, 0, 0], x2), [0, 0, -1])


# ---------------------------------------------------------------------------------------------
# Line constellation (eq. 33-42)


def random_scale(rng):
    """A factor in +-[1e-3, 1e3]: directions need not be unit nor point a particular way."""
    return rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-3, 3)


@given(seed=seeds, log_distance=log_scales, between=st.floats(0.05, np.pi - 0.05))
@settings(derandomize=True, max_examples=300)
def test_skew_lines_with_known_distance(seed, log_distance, between):
    rng = np.random.default_rng(seed)
    frame = rotation(seed)
    normal, distance = frame[:, 2], 10.0**log_distance
    phi = rng.uniform(0, 2 * np.pi)
    d0 = random_scale(rng) * (np.cos(phi) * frame[:, 0] + np.sin(phi) * frame[:, 1])
    d1 = random_scale(rng) * (np.cos(phi + between) * frame[:, 0] + np.sin(phi + between) * frame[:, 1])
    qs = rng.uniform(-10, 10, 3)
    qt = qs - distance * normal
    s, t = rng.uniform(-5, 5, 2)
    q0, q1 = qs - s * d0, qt - t * d1
    lc = core.line_constellation(q0=q0, d0=d0, q1=q1, d1=d1)
    assert lc.relation == "skew"
    tol = 1e-11 * (10 + distance)
    assert lc.distance == pytest.approx(distance, abs=tol)
    np.testing.assert_allclose(lc.closest_on_first, qs, atol=100 * tol)
    np.testing.assert_allclose(lc.closest_on_second, qt, atol=100 * tol)
    # Independent reference: least squares of q0 + s d0 = q1 + t d1.
    (s_ref, t_ref), *_ = np.linalg.lstsq(np.column_stack([d0, -d1]), q1 - q0, rcond=None)
    assert lc.s == pytest.approx(s_ref, rel=1e-9, abs=1e-9 / np.linalg.norm(d0))
    assert lc.t == pytest.approx(t_ref, rel=1e-9, abs=1e-9 / np.linalg.norm(d1))


@given(seed=seeds)
@settings(derandomize=True, max_examples=200)
def test_intersecting_lines(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-10, 10, 3)
    d0, d1 = random_scale(rng) * rng.normal(size=3), random_scale(rng) * rng.normal(size=3)
    if np.linalg.norm(np.cross(d0, d1)) / (np.linalg.norm(d0) * np.linalg.norm(d1)) < 1e-3:
        return  # nearly parallel directions: not this test's subject
    lc = core.line_constellation(x - 0.3 * d0, d0, x + 0.7 * d1, d1)
    assert lc.relation == "intersecting"
    assert lc.s == pytest.approx(0.3, rel=1e-9) and lc.t == pytest.approx(-0.7, rel=1e-9)
    np.testing.assert_allclose(lc.closest_on_first, x, atol=1e-9)
    assert lc.distance < core.LINE_DISTANCE_TOLERANCE


@given(seed=seeds, log_distance=log_scales)
@settings(derandomize=True, max_examples=200)
def test_parallel_lines_non_unit_directions(seed, log_distance):
    rng = np.random.default_rng(seed)
    frame, distance = rotation(seed), 10.0**log_distance
    q0 = rng.uniform(-10, 10, 3)
    d0, d1 = random_scale(rng) * frame[:, 0], random_scale(rng) * frame[:, 0]
    t = rng.uniform(-4, 4)
    q1 = q0 + distance * frame[:, 1] - t * d1
    lc = core.line_constellation(q0, d0, q1, d1)
    assert lc.relation == "parallel"
    assert lc.s == 0.0
    assert lc.t == pytest.approx(t, abs=1e-11 * (1 + 20 / np.linalg.norm(d1)))
    np.testing.assert_array_equal(lc.closest_on_first, q0)
    assert lc.distance == pytest.approx(distance, abs=1e-11 * (10 + distance))
    # the foot point is the perpendicular projection of q0 on L1
    assert abs((lc.closest_on_second - q0) @ d1) < 1e-10 * (10 + distance) * np.linalg.norm(d1)


def test_identical_and_antiparallel_lines():
    lc = core.line_constellation([1, 2, 3], [0, 0, 2], [1, 2, -1], [0, 0, -0.5])
    assert lc.relation == "identical"
    assert (lc.s, lc.t, lc.distance) == (0.0, -8.0, 0.0)
    np.testing.assert_array_equal(lc.closest_on_second, [1, 2, 3])


def test_tolerances_are_respected():
    q0, d0, q1, d1 = [0, 0, 0], [1, 0, 0], [0, 0, 1e-6], [0, 1, 0]
    assert core.line_constellation(q0, d0, q1, d1).relation == "skew"
    assert core.line_constellation(q0, d0, q1, d1, distance_tolerance=1e-5).relation == "intersecting"
    tilted = [1, 1e-6, 0]
    assert core.line_constellation(q0, d0, [0, 1, 0], tilted).relation == "intersecting"
    assert core.line_constellation(q0, d0, [0, 1, 0], tilted, angle_tolerance=1e-5).relation == "parallel"
    assert core.LINE_ANGLE_TOLERANCE == 1e-9 and core.LINE_DISTANCE_TOLERANCE == 1e-9


# ---------------------------------------------------------------------------------------------
# Kabsch (eq. 51-60)


def transform_points(m, points):
    return points @ m[:3, :3].T + m[:3, 3]


@given(seed=seeds, n=st.integers(3, 50))
@settings(derandomize=True, max_examples=300)
def test_kabsch_recovers_exact_rigid_transform(seed, n):
    rng = np.random.default_rng(seed)
    r, t = rotation(seed), rng.uniform(-10, 10, 3)
    a = rng.uniform(-2, 2, (n, 3))
    m = core.kabsch(a=a, b=a @ r.T + t)
    assert m.shape == (4, 4)
    np.testing.assert_allclose(m[:3, :3], r, atol=EXACT)
    np.testing.assert_allclose(m[:3, 3], t, atol=10 * EXACT)
    np.testing.assert_array_equal(m[3], [0, 0, 0, 1])


@given(seed=seeds, n=st.integers(3, 30), noise=st.floats(0.0, 0.2), reflect=st.booleans())
@settings(derandomize=True, max_examples=300)
def test_kabsch_matches_scipy_align_vectors(seed, n, noise, reflect):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (n, 3))
    mirror = np.diag([1.0, 1.0, -1.0]) if reflect else np.eye(3)
    b = a @ (rotation(seed) @ mirror).T + rng.uniform(-5, 5, 3) + noise * rng.normal(size=(n, 3))
    ac, bc = a - a.mean(axis=0), b - b.mean(axis=0)
    if np.linalg.svd(ac, compute_uv=False)[1] < 1e-3 or np.linalg.svd(ac.T @ bc, compute_uv=False)[1] < 1e-3:
        return  # (nearly) degenerate draws are tested separately
    m = core.kabsch(a, b)
    # scipy: align_vectors(b, a) minimises sum |b_i - R a_i|^2 over proper rotations.
    reference, _ = Rotation.align_vectors(bc, ac)
    np.testing.assert_allclose(m[:3, :3], reference.as_matrix(), atol=REFERENCE)
    assert np.linalg.det(m[:3, :3]) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(m[:3, 3], b.mean(axis=0) - m[:3, :3] @ a.mean(axis=0), atol=1e-12)


def test_kabsch_reflection_gives_best_proper_rotation():
    rng = np.random.default_rng(5)
    a = rng.uniform(-1, 1, (12, 3))
    b = a * [1.0, 1.0, -1.0]  # a pure reflection: no rotation fits exactly
    m = core.kabsch(a, b)
    assert np.linalg.det(m[:3, :3]) == pytest.approx(1.0, abs=1e-14)
    best = np.sum((transform_points(m, a) - b) ** 2)
    for k in range(50):  # no other proper rotation (with its optimal translation) does better
        r = Rotation.from_rotvec(1e-3 * Rotation.random(random_state=k).as_rotvec()).as_matrix() @ m[:3, :3]
        t = b.mean(axis=0) - r @ a.mean(axis=0)
        assert np.sum((a @ r.T + t - b) ** 2) >= best


# ---------------------------------------------------------------------------------------------
# Results: repr and read-only attributes


def test_result_reprs_and_attributes():
    fit = core.fit_plane(np.eye(3))
    assert repr(fit).startswith("PlaneFit(centroid=[0.333")
    circle = core.fit_circle_3d(circle_points(np.eye(3), np.zeros(3), 1.0, 0.0, 2.0, 5))
    assert repr(circle).startswith("Circle3D(center=[") and "rms_residual=" in repr(circle)
    assert repr(core.fit_circle_2d([[1, 0], [0, 1], [-1, 0]])).startswith("Circle2D(center=[")
    lc = core.line_constellation([0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0])
    assert repr(lc).startswith("LineConstellation(relation='skew', s=0.0, t=0.0")
    with pytest.raises(AttributeError):
        circle.radius = 2.0
    with pytest.raises(AttributeError):
        lc.relation = "parallel"


# ---------------------------------------------------------------------------------------------
# Bad inputs: ValueError with a message that names the problem, never a crash

GOOD3 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.5]])
CIRCLE3 = circle_points(np.eye(3), np.zeros(3), 1.0, 0.0, 2.0, 6)
LINE3 = np.outer(np.arange(5.0), [1.0, 2.0, 3.0]) + [1.0, 0.0, -1.0]
SAME3 = np.tile([1.0, 2.0, 3.0], (5, 1))
HUGE3 = np.array([[1.7e308, 0, 0], [-1.7e308, 0, 0], [-1.7e308, 1, 0], [0, 0, 1]])
NAN3 = np.where(np.arange(12).reshape(4, 3) == 7, np.nan, GOOD3)
INF3 = np.where(np.arange(12).reshape(4, 3) == 2, -np.inf, GOOD3)

POINT_SET_FUNCTIONS = [core.fit_plane, core.fit_circle_3d, core.oriented_circle_3d, lambda p: core.kabsch(p, p)]


@pytest.mark.parametrize("fn", POINT_SET_FUNCTIONS)
@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((4, 2)), r"must have shape \(N, 3\), got \(4, 2\)"),
        (np.zeros(3), r"must have shape \(N, 3\), got \(3,\)"),
        (np.zeros((2, 3, 3)), r"must have shape \(N, 3\), got \(2, 3, 3\)"),
        (np.zeros((0, 3)), "at least 3"),
        (GOOD3[:2], "at least 3"),
        (NAN3, "NaN or Inf"),
        (INF3, "NaN or Inf"),
        (LINE3, "collinear"),
        (SAME3, "coincid"),
        (HUGE3, "overflows"),
        ([["a", "b", "c"]] * 3, "must be a number or an array of numbers"),
        ([[1, 2, 3], [1, 2]], "must be a number or an array of numbers"),
        (None, r"must have shape \(N, 3\), got \(\)"),
    ],
)
def test_point_sets_reject_bad_input(fn, points, message):
    with pytest.raises(ValueError, match=message):
        fn(points)


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((4, 3)), r"must have shape \(N, 2\), got \(4, 3\)"),
        (np.zeros((2, 2)), "at least 3"),
        ([[0, 0], [1, 1], [np.nan, 2]], "NaN or Inf"),
        ([[0, 1], [1, 3], [2, 5], [3, 7]], "collinear"),
        ([[1, 2]] * 4, "coincide"),
        ([[0, 0], [1, 1], [0, 0], [1, 1]], "collinear"),
    ],
)
def test_circle_2d_rejects_bad_input(points, message):
    with pytest.raises(ValueError, match=message):
        core.fit_circle_2d(points)


def test_kabsch_rejects_mismatched_or_uncorrelated_sets():
    with pytest.raises(ValueError, match="same number"):
        core.kabsch(GOOD3, GOOD3[:3])
    with pytest.raises(ValueError, match=r"a must have shape \(N, 3\)"):
        core.kabsch(np.zeros((4, 2)), GOOD3)
    with pytest.raises(ValueError, match=r"b must have shape \(N, 3\)"):
        core.kabsch(GOOD3, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="points of b are coincident or collinear"):
        core.kabsch(GOOD3, LINE3[:4])
    with pytest.raises(ValueError, match="points of b are coincident or collinear"):
        core.kabsch(GOOD3, SAME3[:4])
    with pytest.raises(ValueError, match="points of a are coincident or collinear"):
        core.kabsch(LINE3[:4], GOOD3)
    with pytest.raises(ValueError, match="b contains NaN or Inf"):
        core.kabsch(GOOD3, NAN3)
    sa = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0], [0, 0, 0]], float)
    sb = np.array([[0, 1, 0], [0, 1, 0], [0, -1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0]], float)
    with pytest.raises(ValueError, match="rank < 2"):
        core.kabsch(sa, sb)


@pytest.mark.parametrize(
    "x1, x2, message",
    [
        ([1, 0, 0], [1, 0, 0], "coincident, diametrically opposite"),
        ([1, 0, 0], [-1, 0, 0], "coincident, diametrically opposite"),
        ([0, 0, 0], [0, 1, 0], "at the centre"),
        ([1, 0, 0], [0, np.inf, 0], "x2 contains NaN or Inf"),
        ([1, 0], [0, 1, 0], r"x1 must have shape \(3,\), got \(2,\)"),
    ],
)
def test_correct_normal_sign_rejects_bad_input(x1, x2, message):
    with pytest.raises(ValueError, match=message):
        core.correct_normal_sign([0, 0, 1], [0, 0, 0], x1, x2)


def test_correct_normal_sign_rejects_zero_normal():
    with pytest.raises(ValueError, match="normal has zero length"):
        core.correct_normal_sign([0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0])


def test_oriented_circle_rejects_coincident_first_points():
    points = CIRCLE3.copy()
    points[1] = points[0]
    with pytest.raises(ValueError, match="rotation direction is undefined"):
        core.oriented_circle_3d(points)


@pytest.mark.parametrize(
    "args, kwargs, message",
    [
        (([0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0]), {}, "d0 has zero length"),
        (([0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0]), {}, "d1 has zero length"),
        (([np.nan, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]), {}, "q0 contains NaN or Inf"),
        (([0, 0, 0], [1, 0, 0], [1, np.inf, 0], [0, 1, 0]), {}, "q1 contains NaN or Inf"),
        (([0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]), {}, r"q0 must have shape \(3,\), got \(2,\)"),
        (([0, 0, 0], [[1, 0, 0]] * 2, [1, 0, 0], [0, 1, 0]), {}, r"d0 must have shape \(3,\), got \(2, 3\)"),
        (([0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]), {"angle_tolerance": -1.0}, "angle_tolerance"),
        (([0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]), {"angle_tolerance": 1.0}, "angle_tolerance"),
        (([0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]), {"distance_tolerance": np.nan}, "distance_tolerance"),
        (([1e308, 0, 0], [1, 0, 0], [-1e308, 0, 0], [0, 1, 0]), {}, "overflows"),
        (([0, 0, 0], [1, 0, 0], [0, 1e200, 0], [1, 1e-150, 0]), {"angle_tolerance": 0.0}, "overflow"),
    ],
)
def test_line_constellation_rejects_bad_input(args, kwargs, message):
    with pytest.raises(ValueError, match=message):
        core.line_constellation(*args, **kwargs)
