"""A noisy scan of a known room registers onto the room's mesh: a standard point-to-point ICP
(scipy's cKDTree for the nearest samples, scipy's Rotation.align_vectors for the Kabsch step, on
trimesh's surface samples; none of it ours) gives the identity for an instrument where the model
says it is, and the displacement of its base for one that was set up elsewhere."""

import numpy as np
import pytest

import rtsceres

trimesh = pytest.importorskip("trimesh")
spatial = pytest.importorskip("scipy.spatial")
from scipy.spatial.transform import Rotation  # noqa: E402

#: Where point-to-point ICP stops: the nearest-sample assignment against 500,000 random surface
#: samples (about 2 cm apart on the room's 240 m^2) has fixed points off the truth, measured at
#: 0.10-0.30 mm and 0.06-0.24 mrad with the instrument's noise and 0.25 mm, 0.06-0.24 mrad without
#: it (the noise alone would give ~0.02 mm: 1 mm over ~3,000 points per wall); the displacement
#: registered is 100 mm and 27 mrad.
TRANSLATION_TOLERANCE = 1.5e-3
ROTATION_TOLERANCE = 0.6e-3
#: The instrument's noise: a 1" instrument with a 1 mm + 1.5 ppm EDM.
NOISE = rtsceres.NoiseModel(angle_arcsec=1.0, distance_mm=1.0, distance_ppm=1.5, seed=11)
#: The displacement of the base: roll, pitch, yaw (rad) and x, y, z (m) (rtsceres.euler_pose_to_matrix).
DISPLACEMENT = np.array([0.004, -0.006, np.radians(1.5), 0.08, -0.05, 0.02])


def make_room():
    """A 9 x 7 x 3.2 m room around the instrument, off-centre, with a pillar, a round table and a desk
    (which break the box's symmetries), and 500,000 samples of its surface."""
    parts = [trimesh.creation.box(extents=(9.0, 7.0, 3.2)), trimesh.creation.box(extents=(0.6, 0.6, 3.2)),
             trimesh.creation.cylinder(radius=0.4, height=1.1), trimesh.creation.box(extents=(1.8, 0.9, 0.75))]
    for part, shift in zip(parts, [(0.7, 1.2, 0.3), (-2.5, 3.0, 0.3), (2.8, -1.6, -0.75), (1.5, 3.5, -0.9)]):
        part.apply_translation(shift)
    mesh = trimesh.util.concatenate(parts)
    samples, _ = trimesh.sample.sample_surface(mesh, 500_000, seed=3)
    scene = rtsceres.Scene()
    scene.add_mesh("room", mesh.vertices, mesh.faces)
    return scene, samples, spatial.cKDTree(samples)


@pytest.fixture(scope="module")
def room():
    return make_room()


def icp(source, tree, target, iterations=400):
    """Point-to-point ICP (Besl and McKay 1992): the rigid (R, t) that takes `source` onto the
    points of `target` (indexed by `tree`), from the identity; pairs farther than three times
    the median gap are left out; stops when the nearest samples no longer change."""
    R, t = np.eye(3), np.zeros(3)
    threshold, previous = 0.5, None
    for _ in range(iterations):
        moved = source @ R.T + t
        gap, nearest = tree.query(moved, distance_upper_bound=threshold)
        keep = gap < threshold
        if previous is not None and np.array_equal(nearest, previous):
            break
        previous = nearest
        a, b = moved[keep], target[nearest[keep]]
        step, _ = Rotation.align_vectors(b - b.mean(axis=0), a - a.mean(axis=0))   # Kabsch
        dR = step.as_matrix()
        R, t = dR @ R, dR @ t + b.mean(axis=0) - dR @ a.mean(axis=0)
        threshold = max(3.0 * np.median(gap[keep]), 0.02)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def registered_scan(room, actual_base):
    """The scan of an instrument whose base is `actual_base`, its points computed, as its user
    does, with the model that says where it stands; and the ICP of them onto the room."""
    scene, samples, tree = room
    model = rtsceres.VirtualRTS.preset("plt300").truth
    actual = rtsceres.KinematicModel(base=actual_base, joints=model.joints, tools=model.tools, cameras=model.cameras)
    phi = np.linspace(0.0, 2 * np.pi, 180, endpoint=False)[:, None]
    theta = np.linspace(0.35, np.pi - 0.35, 72)
    cloud = rtsceres.scan(actual, phi, theta, scene, noise=NOISE)
    valid = cloud.valid
    assert valid.mean() > 0.999                # a closed room: every ray hits, but for one through a seam
    points = model.edm_point(cloud.phi[valid], cloud.theta[valid], cloud.distance[valid])
    return model, icp(points, tree, samples)


def assert_rigid_close(T, expected):
    error = np.linalg.inv(expected) @ T
    assert np.linalg.norm(error[:3, 3]) < TRANSLATION_TOLERANCE, error[:3, 3]
    assert np.linalg.norm(Rotation.from_matrix(error[:3, :3]).as_rotvec()) < ROTATION_TOLERANCE


def test_a_scan_from_where_the_model_says_registers_to_the_identity(room):
    model = rtsceres.VirtualRTS.preset("plt300").truth
    _, T = registered_scan(room, model.base)
    assert_rigid_close(T, np.eye(4))


def test_a_displaced_instrument_registers_to_its_displacement(room):
    # the instrument stands at D base instead of base: the points its model computes are D^-1 of
    # the true ones, and the registration that puts them back onto the room is D
    model = rtsceres.VirtualRTS.preset("plt300").truth
    D = rtsceres.euler_pose_to_matrix(DISPLACEMENT)
    _, T = registered_scan(room, D @ model.base)
    assert_rigid_close(T, D)
    assert np.linalg.norm(T[:3, 3]) > 50 * TRANSLATION_TOLERANCE    # the check above can fail
