"""A motorised theodolite with an EDM and a camera in plain numpy, for tests that need an
instrument rtsceres did not build: its own axis construction (a tilted vertical axis, a tilted and
offset trunnion axis, index errors, a collimated EDM beam off the axes, a camera off the line of
sight with fu != fv and skew), none of rtsceres's kinematics. It measures as a real instrument
reports: the motors stop within a positioning tolerance of the command, the angles are read with
encoder noise at the display resolution, the EDM and the camera measure at the actual pointing,
and the coordinates are output at 0.1 mm.

Conventions (those of the recordings it writes): Hz phi turns clockwise seen from above, from +y
towards +x; V theta is the zenith angle; at (0, pi/2) the telescope looks along +y. The camera's
x axis is along u (to the right), its y axis along v (down), its z axis the view direction.
"""

from __future__ import annotations

import math

import numpy as np

ARCSEC = math.pi / 648000.0
MGON = math.pi / 200000.0


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rotation(axis, angle):
    """Rotation matrices (..., 3, 3) by `angle` (...) about the unit `axis` (3,) (Rodrigues)."""
    k = unit(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    a = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)


def small_rotation(rx, ry, rz):
    return rotation([1.0, 0.0, 0.0], rx) @ rotation([0.0, 1.0, 0.0], ry) @ rotation([0.0, 0.0, 1.0], rz)


class NumpyTheodolite:
    """One instrument drawn from `rng`: every error a few arc seconds or millimetres, as on a
    surveying instrument in adjustment."""

    def __init__(self, rng: np.random.Generator):
        g = lambda scale, n=None: rng.normal(0.0, scale, n)  # noqa: E731
        # vertical axis: through o1, tilted by ~20"; Hz index h0
        self.o1 = np.array([g(1e-3), g(1e-3), g(1e-3)])
        self.a1 = unit([g(20 * ARCSEC), g(20 * ARCSEC), 1.0])
        self.h0 = g(0.002)
        x = unit(np.array([1.0, 0.0, 0.0]) - self.a1[0] * self.a1)
        self.alidade0 = np.stack([x, np.cross(self.a1, x), self.a1], axis=1)  # columns: alidade x, y, z
        # trunnion axis in the alidade frame: tilted by ~30" in the x-z plane, offset by ~0.5 mm
        i = g(30 * ARCSEC)
        self.t_al = np.array([math.cos(i), 0.0, math.sin(i)])
        self.p_al = np.array([g(0.5e-3), g(0.5e-3), g(1e-3)])
        z = unit(np.array([0.0, 0.0, 1.0]) - self.t_al[2] * self.t_al)
        self.telescope0 = np.stack([self.t_al, np.cross(z, self.t_al), z], axis=1)  # at V = 0: z to the zenith
        self.v0 = g(20 * ARCSEC)
        # EDM: beam collimated by ~20" off the telescope's z, origin ~1 mm off the axes
        c = g(20 * ARCSEC)
        self.edm_dir = np.array([math.sin(c), g(5 * ARCSEC), math.cos(c)])
        self.edm_dir = unit(self.edm_dir)
        self.edm_origin = np.array([g(1e-3), g(1e-3), 0.0])
        # camera: a few mm off the line of sight, turned by ~1 mrad; fu != fv and skew
        self.cam_origin = np.array([g(3e-3), g(3e-3), g(2e-3)])
        self.cam_rotation = small_rotation(g(1e-3), g(1e-3), g(1e-3))
        fu = 2600.0 * (1.0 + g(0.01))
        self.intrinsics = dict(fu=fu, fv=fu * (1.0 + 1e-3 + g(5e-4)), skew=float(g(0.5)), cu=639.5 + g(3.0),
                               cv=479.5 + g(3.0), width=1280, height=960)

    # ---- the exact geometry at actual angles (..., broadcast) ----------------------------------
    def _telescope(self, hz, v):
        """(origin (..., 3), axes (..., 3, 3)) of the telescope frame at actual angles."""
        hz, v = np.broadcast_arrays(np.asarray(hz, float), np.asarray(v, float))
        A = rotation(self.a1, -(hz + self.h0)) @ self.alidade0  # (..., 3, 3)
        T = rotation(self.t_al, -(v + self.v0)) @ self.telescope0  # in the alidade frame
        origin = self.o1 + np.einsum("...ij,j->...i", A, self.p_al)
        return origin, A @ T

    def edm_point(self, hz, v, d):
        origin, axes = self._telescope(hz, v)
        o = origin + np.einsum("...ij,j->...i", axes, self.edm_origin)
        b = np.einsum("...ij,j->...i", axes, self.edm_dir)
        return o + np.asarray(d, float)[..., None] * b

    def camera_point(self, hz, v, u, w, d):
        """The point at ray length d through pixel (u, w)."""
        k = self.intrinsics
        y = (np.asarray(w, float) - k["cv"]) / k["fv"]
        x = (np.asarray(u, float) - k["cu"] - k["skew"] * y) / k["fu"]
        ray = unit(np.stack(np.broadcast_arrays(x, y, np.ones_like(x)), axis=-1))
        origin, axes = self._telescope(hz, v)
        cam = axes @ self.cam_rotation
        c = origin + np.einsum("...ij,j->...i", axes, self.cam_origin)
        return c + np.asarray(d, float)[..., None] * np.einsum("...ij,...j->...i", cam, ray)


class SurveyReadings:
    """How the instrument reports, with a 1" instrument's datasheet values: positioning within
    +-tolerance (uniform), encoder noise `angle` per reading displayed at `angle_quantum`, EDM
    noise a + b ppm along the beam, target centring 0.1 px, coordinates output at 0.1 mm."""

    def __init__(self, rng, *, angle=1.0 * ARCSEC, tolerance=0.3 * MGON, angle_quantum=0.1 * ARCSEC,
                 distance=1e-3, ppm=1.5, pixel=0.1, quantum=1e-4):
        self.rng, self.angle, self.tolerance, self.angle_quantum = rng, angle, tolerance, angle_quantum
        self.distance, self.ppm, self.pixel, self.quantum = distance, ppm, pixel, quantum

    def position(self, hz, v):
        """(actual, read) angle pairs after a positioning to the commanded (hz, v)."""
        actual = np.array([hz, v]) + self.rng.uniform(-self.tolerance, self.tolerance, 2)
        read = actual + self.rng.normal(0.0, self.angle, 2)
        return actual, np.round(read / self.angle_quantum) * self.angle_quantum

    def edm(self, instrument, actual, d):
        d = np.asarray(d, float)
        measured = d + self.rng.normal(0.0, 1.0, d.shape) * (self.distance + 1e-6 * self.ppm * d)
        return self._round(instrument.edm_point(actual[0], actual[1], measured))

    def camera(self, instrument, actual, pixels, d):
        u = pixels[:, 0] + self.rng.normal(0.0, self.pixel, len(pixels))
        w = pixels[:, 1] + self.rng.normal(0.0, self.pixel, len(pixels))
        return self._round(instrument.camera_point(actual[0], actual[1], u, w, d))

    def _round(self, p):
        return np.round(p / self.quantum) * self.quantum


def write_sdk_csv(path, instrument, readings, positions, edm_distances, pixels, cam_distance):
    """The README's long CSV (format 2, with faces) as an SDK export would write it: per
    position the angles read after positioning, the EDM points and the camera points measured at
    the actual pointing. `positions`: (phi, theta, sweep, face) arrays of the commanded protocol."""
    k = instrument.intrinsics
    r = lambda x: repr(float(x))  # noqa: E731
    lines = ["# rtsceres recording, format version: 2"]
    lines += [f"# {key}: {r(k[key])}" for key in ("fu", "fv", "skew", "cu", "cv")]
    lines += [f"# width: {k['width']}", f"# height: {k['height']}"]
    lines.append("position,sweep,face,phi,theta,tool,u,v,d,x,y,z")
    for i, (phi, theta, sweep, face) in enumerate(zip(*positions)):
        actual, read = readings.position(phi, theta)
        head = f"{i},{int(sweep)},{int(face)},{r(read[0])},{r(read[1])}"
        for d, p in zip(edm_distances, readings.edm(instrument, actual, np.asarray(edm_distances))):
            lines.append(f"{head},edm,,,{r(d)},{r(p[0])},{r(p[1])},{r(p[2])}")
        for (u, w), p in zip(pixels, readings.camera(instrument, actual, np.asarray(pixels), cam_distance)):
            lines.append(f"{head},cam,{r(u)},{r(w)},{r(cam_distance)},{r(p[0])},{r(p[1])},{r(p[2])}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


class NumpyDriver:
    """The device API `rtsceres.model_errors` compares a model with (measure_edm, backproject,
    camera), from the instrument's exact geometry: no noise, the commanded angles are the actual."""

    def __init__(self, instrument, camera):
        self.instrument, self.camera = instrument, camera

    def measure_edm(self, phi, theta, d):
        return self.instrument.edm_point(phi, theta, d)

    def backproject(self, phi, theta, u, v, d):
        return self.instrument.camera_point(phi, theta, u, v, d)
