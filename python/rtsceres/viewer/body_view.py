"""The instrument's body in the live view: the URDF's visuals (`rtsceres.files.instrument_body`:
tribrach, alidade with its standards, telescope tube, a marker rod along each tool's ray) on
frames that turn with the axes.

Each link is a scene node ``/instrument/<link>`` holding its parts at their poses in the link's
frame; ``update(phi, theta)`` moves the link nodes to `rtsceres.files.link_poses.link_poses`,
so one update per frame sets a handful of poses, whatever the parts.
"""

from __future__ import annotations

from typing import Dict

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

    def __init__(self, scene, model, body: InstrumentBody = InstrumentBody()):
        self.origins = joint_origins(model)
        self.links: Dict[str, object] = {}
        self.bodies = link_bodies(self.origins, sorted(model.tools), body)  # {link: LinkBody}
        for link, link_body in self.bodies.items():
            node = scene.add_frame(f"{ROOT}/{link}", show_axes=False)
            self.links[link] = node
            for part in link_body.parts:
                name = f"{ROOT}/{link}/{part.name}"
                R, p = part.pose[:3, :3], part.pose[:3, 3]
                color = _rgb(part.material)
                if part.shape == "box":
                    scene.add_box(name, dimensions=tuple(part.size), color=color, wxyz=wxyz(R), position=p)
                elif part.shape == "cylinder":
                    vertices, faces = cylinder_mesh(*part.size)
                    scene.add_mesh_simple(name, vertices, faces, color=color, wxyz=wxyz(R), position=p)
                else:
                    scene.add_icosphere(name, radius=float(part.size[0]), color=color, position=p)
        self.update(0.0, 0.5 * np.pi)

    def poses(self, phi: float, theta: float) -> Dict[str, np.ndarray]:
        return link_poses(self.origins, phi, theta)

    def update(self, phi: float, theta: float) -> Dict[str, np.ndarray]:
        """Move the links to the pointing (phi, theta); returns their poses."""
        poses = self.poses(phi, theta)
        for link, node in self.links.items():
            T = poses[link]
            node.wxyz = wxyz(T[:3, :3])
            node.position = T[:3, 3]
        return poses
