"""The instrument's body in the live view: the URDF's visuals (`rtsceres.files.instrument_body`:
tribrach, alidade with its standards, telescope tube, a marker rod along each tool's ray) on
frames that turn with the axes.

The links are nested scene nodes as in the URDF: ``/instrument/reference`` (the root link),
``.../alidade`` (its pose relative to the reference: O_phi Rz(phi)), ``.../alidade/telescope``
(O_theta Rz(theta)) and ``.../telescope/<tool>`` (the fixed mount), each holding its parts at
their poses in the link's frame. ``update(phi, theta)`` sets the two joint nodes' orientations
and nothing else: whatever hangs on the telescope (parts, the EDM beam, the camera frustum) moves
with it in the page. A joint node's position is its origin's (Rz has no translation), sent once;
its orientation is the origin's quaternion times the joint's turn about z, a product of two
quaternions computed once per frame (no matrices).
"""

from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np

from rtsceres.files.instrument_body import MATERIALS, InstrumentBody, link_bodies
from rtsceres.files.urdf import joint_origins
from rtsceres.files.link_poses import link_poses, wxyz

__all__ = ["BodyView", "ROOT"]

#: The scene node under which the instrument's links hang.
ROOT = "/instrument"
# Sides of the polygon a cylinder is drawn with: smooth at the view's scale, few triangles.
_CYLINDER_SECTIONS = 32


def _rgb(material: str):
    r, g, b, _ = MATERIALS[material]
    return (int(round(255 * r)), int(round(255 * g)), int(round(255 * b)))


def cylinder_mesh(radius: float, length: float, sections: int = _CYLINDER_SECTIONS):
    """(vertices, faces) of a closed cylinder along z, centred at the origin."""
    a = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    bottom = np.column_stack([ring, np.full(sections, -0.5 * length)])
    top = np.column_stack([ring, np.full(sections, 0.5 * length)])
    vertices = np.vstack([bottom, top, [[0.0, 0.0, -0.5 * length], [0.0, 0.0, 0.5 * length]]])
    i = np.arange(sections)
    j = (i + 1) % sections
    cb, ct = 2 * sections, 2 * sections + 1
    faces = np.vstack([np.column_stack([i, j, sections + j]), np.column_stack([i, sections + j, sections + i]),
                       np.column_stack([np.full(sections, cb), j, i]),
                       np.column_stack([np.full(sections, ct), sections + i, sections + j])])
    return vertices.astype(np.float32), faces.astype(np.uint32)


class BodyView:
    """The instrument's parts on link nodes of a viser scene (module docstring)."""

    def __init__(self, scene, model, body: InstrumentBody = InstrumentBody(), shadows: bool = True):
        """shadows: whether the parts cast and receive shadows (viser's default; `LiveView`'s
        plain look draws none)."""
        shadow = {"cast_shadow": bool(shadows), "receive_shadow": bool(shadows)}
        self.origins = joint_origins(model)
        self.links: Dict[str, object] = {}
        self.paths: Dict[str, str] = {"reference": f"{ROOT}/reference"}
        self.paths["alidade"] = self.paths["reference"] + "/alidade"
        self.paths["telescope"] = self.paths["alidade"] + "/telescope"
        mounts = {joint[:-len("_mount")]: T for joint, T in self.origins.items() if joint.endswith("_mount")}
        for tool in mounts:
            self.paths[tool] = f"{self.paths['telescope']}/{tool}"
        self.bodies = link_bodies(self.origins, sorted(model.tools), body)  # {link: LinkBody}
        joints = {"alidade": self.origins["phi"], "telescope": self.origins["theta"]}
        for link in ("reference", "alidade", "telescope", *sorted(mounts)):
            T = mounts.get(link, joints.get(link, np.eye(4)))   # a joint's node at its origin
            self.links[link] = scene.add_frame(self.paths[link], show_axes=False, wxyz=wxyz(T[:3, :3]),
                                               position=T[:3, 3])
        for link, link_body in self.bodies.items():
            for part in link_body.parts:
                name = f"{self.paths[link]}/{part.name}"
                R, p = part.pose[:3, :3], part.pose[:3, 3]
                color = _rgb(part.material)
                if part.shape == "box":
                    scene.add_box(name, dimensions=tuple(part.size), color=color, wxyz=wxyz(R), position=p, **shadow)
                elif part.shape == "cylinder":
                    vertices, faces = cylinder_mesh(*part.size)
                    scene.add_mesh_simple(name, vertices, faces, color=color, wxyz=wxyz(R), position=p,
                                          **shadow)
                else:
                    scene.add_icosphere(name, radius=float(part.size[0]), color=color, position=p, **shadow)
        # The joints' origins as quaternions: a joint node's orientation is q_origin * q_z(angle).
        self._origin_q = {joint: tuple(float(c) for c in wxyz(self.origins[joint][:3, :3]))
                          for joint in ("phi", "theta")}
        self.update(0.0, 0.5 * np.pi)

    def poses(self, phi: float, theta: float) -> Dict[str, np.ndarray]:
        """{link: pose in the reference frame} at (phi, theta)."""
        return link_poses(self.origins, phi, theta)

    def update(self, phi: Optional[float] = None, theta: Optional[float] = None) -> None:
        """Turn the joints to the pointing (phi, theta); a joint given as None is left as it is."""
        for link, joint, angle in (("alidade", "phi", phi), ("telescope", "theta", theta)):
            if angle is not None:
                _set_orientation(self.links[link], joint_quaternion(self._origin_q[joint], angle))

    def shown_pose(self, link: str) -> np.ndarray:
        """The pose of `link` in the reference frame as the page composes it from the nodes'
        poses (what was sent, not what was computed)."""
        T = np.eye(4)
        chain = ["reference", "alidade", "telescope"]
        if link not in chain:
            chain.append(link)
        for name in chain[:chain.index(link) + 1]:
            node = self.links[name]
            local = np.eye(4)
            local[:3, :3] = _matrix(np.asarray(node.wxyz, dtype=float))
            local[:3, 3] = node.position
            T = T @ local
        return T


def _set_orientation(node, q) -> None:
    """node.wxyz = q, sent even when q is within np.allclose's default tolerance of the node's
    orientation (viser's setter drops such a change: rtol 1e-5, a turn of ~2e-5 rad), so that an
    instrument at rest is shown exactly. viser's own write path (its setter after that check);
    the public setter where a viser lacks it."""
    try:
        from viser import _messages

        impl = node._impl
        current, queue = impl.wxyz, impl.api._queue_scene_message
        message = _messages.SetOrientationMessage(impl.name, q)
    except (ImportError, AttributeError, TypeError):
        node.wxyz = q
        return
    current[:] = q
    queue(message)


def joint_quaternion(origin, angle: float):
    """(w, x, y, z) of O Rz(angle), O's rotation given as the unit quaternion `origin`: the
    Hamilton product origin * (cos(angle/2), 0, 0, sin(angle/2)), with w >= 0."""
    w, x, y, z = origin
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    q = (w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s)
    return q if q[0] >= 0.0 else tuple(-v for v in q)


def _matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
