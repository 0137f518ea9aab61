"""``RayScene.cast(..., out=)``: the hits written into the caller's arrays (a per-frame caller
reuses the arrays of the last cast: no allocation), the same values as a cast into new arrays,
and every kind of unusable array refused before anything is written."""

import numpy as np
import pytest

from rtsceres import _core
from test_ray_scene_build import DISTANCE_TOL_M, UNIT_TOL, height_field, moller_trumbore, rays_into_triangles


@pytest.fixture(scope="module")
def terrain_scene():
    vertices, triangles = height_field(60, seed=21)
    return vertices, triangles, _core.RayScene([(vertices, triangles)])


def test_a_cast_into_the_arrays_of_the_last_one_is_a_fresh_cast(terrain_scene):
    vertices, triangles, scene = terrain_scene
    first = rays_into_triangles(vertices, triangles, 300, seed=22)
    second = rays_into_triangles(vertices, triangles, 300, seed=23)
    out = scene.cast(first[0], first[1], 1)
    fresh = scene.cast(second[0], second[1], 1)
    # Up rays among them: misses overwrite the hits of the last cast too.
    o, d = second[0].copy(), second[1].copy()
    d[::7] *= -1.0
    fresh = scene.cast(o, d, 2)
    written = scene.cast(o, d, 2, out=out)
    assert all(w is given for w, given in zip(written, out))   # the caller's arrays, returned
    for w, f in zip(written, fresh):
        np.testing.assert_array_equal(w, f)
    assert np.all(written[1][::7] == -1) and np.all(np.isinf(written[0][::7]))
    # The hits themselves against numpy's Moller-Trumbore on the triangles hit.
    hit = written[1] >= 0
    tri = vertices[triangles[written[2][hit]]]
    t, b, c = moller_trumbore(o[hit], d[hit], tri[:, 0], tri[:, 1], tri[:, 2])
    np.testing.assert_allclose(written[0][hit], t, rtol=0, atol=DISTANCE_TOL_M)
    np.testing.assert_allclose(written[3][hit], b, rtol=0, atol=UNIT_TOL)
    np.testing.assert_allclose(written[4][hit], c, rtol=0, atol=UNIT_TOL)


def test_unusable_out_arrays_are_refused_before_anything_is_written(terrain_scene):
    vertices, triangles, scene = terrain_scene
    o, d, _ = rays_into_triangles(vertices, triangles, 40, seed=24)
    n = len(o)

    def arrays(i=None, replacement=None):
        a = [np.full(n, 7.0), np.full(n, 7, np.int32), np.full(n, 7, np.int32), np.full((n, 2), 7.0), np.full(n, 7.0)]
        if i is not None:
            a[i] = replacement(a)
        return tuple(a)

    read_only = np.full(n, 7, np.int32)
    read_only.flags.writeable = False
    cases = [
        (arrays(0, lambda a: np.full(n + 1, 7.0)), r"out\[0\] \(distance\) must be a writeable, C-contiguous array of shape \(40,\), got \(41,\)"),
        (arrays(4, lambda a: np.full(n, 7.0, np.float32)), r"out\[4\] \(cosine\) must be a numpy array of float64"),
        (arrays(1, lambda a: np.full(n, 7, np.int64)), r"out\[1\] \(geometry\) must be a numpy array of int32"),
        (arrays(3, lambda a: np.full((2, n), 7.0).T), r"out\[3\] \(barycentric\) must be a writeable, C-contiguous array of shape \(40, 2\)"),
        (arrays(2, lambda a: read_only), r"out\[2\] \(primitive\) must be a writeable"),
        (arrays(4, lambda a: a[0]), r"out\[0\] \(distance\) and out\[4\] \(cosine\) share memory"),
    ]
    # An output over the rays themselves: written while rays still to be read are there.
    block = np.zeros(4 * n)
    directions = block[:3 * n].reshape(n, 3)
    directions[:] = d
    cases.append((arrays(0, lambda a: block[2 * n:3 * n]), r"directions and out\[0\] \(distance\) share memory"))
    for given, message in cases:
        before = [x.copy() for x in given]
        with pytest.raises(ValueError, match=message):
            scene.cast(o, directions if given[0].base is block else d, 1, out=given)
        for x, y in zip(given, before):
            np.testing.assert_array_equal(x, y)   # nothing written
    for wrong in (list(arrays()), arrays()[:4], np.zeros(5)):
        with pytest.raises(TypeError, match="out must be a tuple of five arrays"):
            scene.cast(o, d, 1, out=wrong)
