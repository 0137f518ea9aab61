"""The scene build's triangle records (filled beside Embree's build for large meshes, on the
building thread for small ones) and its index buffer (the mesh's own, shared with Embree): the
hits of a large terrain against a numpy Moller-Trumbore in double precision, triangle by triangle."""

import numpy as np
import pytest

from rtsceres import _core

#: Hit distances of 20-60 m from two double-precision Moller-Trumbore evaluations of the same ray
#: and triangle in different operation orders: ~20 operations of a few ulps of 60 m (1e-14 m).
DISTANCE_TOL_M = 1e-11
#: Barycentrics and |cos| (unit-free, of order 1) from the same two evaluations.
UNIT_TOL = 1e-11


def height_field(cells, seed):
    """A rough terrain of 2 cells^2 triangles over [0, cells] m^2 (z in [-1, 1] m), vertex-major."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(cells + 1.0), np.arange(cells + 1.0), indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), rng.uniform(-1.0, 1.0, x.size)])
    i = np.arange(cells)[:, None] * (cells + 1) + np.arange(cells)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + cells + 1, i.ravel() + cells + 2, i.ravel() + 1
    triangles = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, triangles


def moller_trumbore(origins, directions, v0, v1, v2):
    """Distance, barycentrics (b1, b2) and |cos| of unit rays against one triangle each (numpy)."""
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(directions, e2)
    det = np.einsum("ij,ij->i", e1, p)
    s = origins - v0
    b1 = np.einsum("ij,ij->i", s, p) / det
    q = np.cross(s, e1)
    b2 = np.einsum("ij,ij->i", directions, q) / det
    t = np.einsum("ij,ij->i", e2, q) / det
    n = np.cross(e1, e2)
    cosine = np.abs(np.einsum("ij,ij->i", directions, n)) / np.linalg.norm(n, axis=1)
    return t, np.column_stack([b1, b2]), cosine


def rays_into_triangles(vertices, triangles, count, seed, height=30.0):
    """`count` rays from `height` m up, slanted, each aimed at a point well inside a chosen triangle."""
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(triangles), count, replace=False)
    weights = rng.dirichlet([4.0, 4.0, 4.0], count)  # away from the edges: the hit is this triangle
    target = np.einsum("ik,ikj->ij", weights, vertices[triangles[chosen]])
    origins = target + np.column_stack([rng.uniform(-8, 8, count), rng.uniform(-8, 8, count),
                                        np.full(count, height)])
    directions = target - origins
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    return origins, directions, chosen


@pytest.mark.parametrize("cells", [20, 120])   # 800 triangles (framed in line), 28,800 (beside the build)
def test_hits_are_numpy_moller_trumbore_on_the_triangle_aimed_at(cells):
    vertices, triangles = height_field(cells, seed=3)
    scene = _core.RayScene([(vertices, triangles)])
    origins, directions, chosen = rays_into_triangles(vertices, triangles, 500, seed=4)
    distance, geometry, primitive, barycentric, cosine = scene.cast(origins, directions, 2)
    # A ray may cross a ridge before its target: compare the triangles it actually hit.
    t, b, c = moller_trumbore(origins, directions, *(vertices[triangles[primitive]][:, k] for k in range(3)))
    np.testing.assert_array_equal(geometry, 0)
    assert np.mean(primitive == chosen) > 0.9   # most rays reach the triangle aimed at
    np.testing.assert_allclose(distance, t, rtol=0, atol=DISTANCE_TOL_M)
    np.testing.assert_allclose(barycentric, b, rtol=0, atol=UNIT_TOL)
    np.testing.assert_allclose(cosine, c, rtol=0, atol=UNIT_TOL)


def test_every_mesh_of_a_large_scene_is_framed():
    """Two meshes, the first small and the second large: each hit refined on its own mesh."""
    small, large = height_field(10, seed=5), height_field(100, seed=6)
    moved = (small[0] + [0.0, 0.0, 50.0], small[1])   # the small mesh 50 m up, over the large one
    scene = _core.RayScene([moved, large])
    for mesh, (vertices, triangles) in enumerate([moved, large]):
        # The large mesh's rays start 20 m up, below the small mesh (at 49-51 m over [0, 10]^2).
        origins, directions, _ = rays_into_triangles(vertices, triangles, 100, seed=7 + mesh, height=80.0 - 60.0 * mesh)
        distance, geometry, primitive, barycentric, cosine = scene.cast(origins, directions, 1)
        np.testing.assert_array_equal(geometry, mesh)
        t, b, c = moller_trumbore(origins, directions, *(vertices[triangles[primitive]][:, k] for k in range(3)))
        np.testing.assert_allclose(distance, t, rtol=0, atol=DISTANCE_TOL_M)
        np.testing.assert_allclose(barycentric, b, rtol=0, atol=UNIT_TOL)
        np.testing.assert_allclose(cosine, c, rtol=0, atol=UNIT_TOL)


def test_the_scene_keeps_its_own_copy_of_the_triangles():
    """The index buffer Embree reads is the scene's: the caller's arrays may change afterwards."""
    vertices, triangles = height_field(120, seed=8)
    given = triangles.astype(np.int32)
    scene = _core.RayScene([(vertices, given)])
    origins, directions, _ = rays_into_triangles(vertices, triangles, 200, seed=9)
    before = scene.cast(origins, directions, 1)
    given[:] = given[::-1]
    vertices[:, 2] += 100.0
    after = scene.cast(origins, directions, 1)
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)
