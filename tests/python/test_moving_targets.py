"""Targets on trajectories: callables (scalar or vectorised) and sampled paths (t, xyz)."""

import math

import numpy as np
import pytest

from rtsceres import Scene, Target


def test_callable_scalar_and_vectorised_agree():
    def scalar(t):
        return np.array([math.cos(t), math.sin(t), 2.0])

    def vectorised(t):
        t = np.asarray(t, dtype=float)
        return np.stack([np.cos(t), np.sin(t), np.full_like(t, 2.0)], axis=-1)

    a, b = Target("a", scalar), Target("b", vectorised)
    t = np.linspace(0.0, 7.0, 15)
    expected = np.column_stack([np.cos(t), np.sin(t), np.full(t.size, 2.0)])
    np.testing.assert_array_equal(a.at(t), expected)
    np.testing.assert_array_equal(b.at(t), expected)
    assert a.moving and np.array_equal(a.xyz, [1.0, 0.0, 2.0])
    np.testing.assert_array_equal(a.at(0.5), expected[1])


def test_sampled_path_interpolates_linearly_and_holds_its_ends():
    t = np.array([0.0, 2.0, 3.0])
    xyz = np.array([[0.0, 0.0, 0.0], [4.0, 2.0, -2.0], [4.0, 3.0, -2.0]])
    target = Target("walker", (t, xyz))
    np.testing.assert_array_equal(target.at(1.0), [2.0, 1.0, -1.0])  # halfway along the first leg
    np.testing.assert_array_equal(target.at(2.5), [4.0, 2.5, -2.0])
    np.testing.assert_array_equal(target.at([-5.0, 9.0]), [xyz[0], xyz[-1]])


def test_scene_resolves_moving_targets_at_a_time():
    scene = Scene()
    scene.add("still", (1.0, 2.0, 3.0))
    scene.add("mover", lambda t: np.array([t, 0.0, 0.0]))
    assert scene.resolve("mover", 4.0)[1].tolist() == [4.0, 0.0, 0.0]
    np.testing.assert_array_equal(scene.coordinates_at(2.0), [[1.0, 2.0, 3.0], [2.0, 0.0, 0.0]])
    np.testing.assert_array_equal(scene.coordinates, [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])  # at t = 0
    assert scene.copy() == scene


def test_bad_trajectories_are_refused():
    with pytest.raises(ValueError, match="increase"):
        Target("x", (np.array([0.0, 0.0]), np.zeros((2, 3))))
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        Target("x", (np.array([0.0, 1.0]), np.zeros((3, 3))))
    with pytest.raises(ValueError, match="failed at t"):
        Target("x", lambda t: 1.0 / 0.0)
    with pytest.raises(ValueError, match="NaN"):
        Target("x", lambda t: np.array([math.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="1-d"):
        Target("x", lambda t: np.zeros(3)).at(np.zeros((2, 2)))
