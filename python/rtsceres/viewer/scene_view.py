"""The scene in the live view: surfaces with their textures, prisms (moving ones where they are at
the instrument's time, with their trajectories) and point targets.

Textures: a quad surface (`rtsceres.Surface.quad` with perpendicular edges) is drawn as an image
plane, unlit, so the page shows the texture's own colours (times the albedo) as the camera would;
any other mesh with texture coordinates is drawn textured through trimesh's glTF export, and a
surface without texture in its albedo's colour. A texture is sampled once, at start, into at
most `TEXTURE_PIXELS` on its longer side (bilinear `lookup_rgb`, the renderer's own filter).
"""

from __future__ import annotations

from typing import Dict

import numpy as np

__all__ = ["SceneView", "TEXTURE_PIXELS", "TRAJECTORY_SAMPLES", "TRAJECTORY_WINDOW"]

#: Longest side (pixels) of a texture as the view samples it.
TEXTURE_PIXELS = 512
#: Points a moving prism's trajectory is drawn with.
TRAJECTORY_SAMPLES = 200
#: Seconds of a callable trajectory drawn (sampled trajectories: their own span).
TRAJECTORY_WINDOW = 60.0
# |cos| of the angle between a quad's edges below which it is drawn as an image plane.
_RIGHT_ANGLE = 1e-6
_PRISM_COLOR = (255, 200, 0)
_TARGET_COLOR = (230, 80, 0)
# Drawn radius (m) of point targets, and least one of prisms (a 1 cm prism is a dot from afar).
_TARGET_RADIUS = 0.02


def texture_image(surface) -> np.ndarray:
    """(H, W, 3) uint8: the surface's texture times its albedo, row 0 at t = 0."""
    texture = surface.texture
    rgb = getattr(texture, "rgb", None)
    grey = getattr(texture, "image", None)
    if rgb is not None or grey is not None:
        h, w = (rgb if rgb is not None else grey).shape[:2]
        scale = min(1.0, TEXTURE_PIXELS / max(h, w))
        h, w = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    else:
        h = w = TEXTURE_PIXELS
    s, t = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    colour = np.asarray(texture.lookup_rgb(s, t), dtype=float) * np.asarray(surface.rgb_albedo, dtype=float)
    return np.clip(np.round(255.0 * colour), 0, 255).astype(np.uint8)


def _quad_frame(surface):
    """(centre, R, width, height) of a rectangular quad surface, else None."""
    source = surface.source
    if not source or source[0] != "quad":
        return None
    o, a, b = (np.asarray(v, dtype=float) for v in source[1:])
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    if abs(a @ b) > _RIGHT_ANGLE * la * lb:
        return None
    x, y = a / la, b / lb  # the image plane's x along its columns, y along its rows (row 0 at -y)
    R = np.column_stack([x, y, np.cross(x, y)])
    return o + 0.5 * (a + b), R, la, lb


class SceneView:
    """A scene's surfaces, prisms and targets in a viser scene (module docstring)."""

    def __init__(self, scene_api, scene, shadows: bool = True):
        """shadows: whether the surfaces, prisms and targets cast and receive shadows (viser's
        default; `LiveView`'s plain look draws none)."""
        from rtsceres.files.link_poses import wxyz

        shadow = {"cast_shadow": bool(shadows), "receive_shadow": bool(shadows)}
        self.scene = scene
        self.moving: Dict[str, object] = {}
        self.quads: Dict[str, tuple] = {}
        for surface in scene.surfaces:
            name = f"/scene/surfaces/{surface.name}"
            quad = _quad_frame(surface)
            if surface.texture is not None and quad is not None:
                centre, R, width, height = quad
                scene_api.add_image(name, texture_image(surface), render_width=float(width),
                                    render_height=float(height), format="png", wxyz=wxyz(R), position=centre,
                                    **shadow)
                self.quads[surface.name] = quad
            elif surface.texture is not None:
                scene_api.add_mesh_trimesh(name, self._textured(surface), **shadow)
            else:
                colour = tuple(int(round(255 * c)) for c in np.asarray(surface.rgb_albedo, dtype=float))
                scene_api.add_mesh_simple(name, surface.vertices.astype(np.float32),
                                          surface.triangles.astype(np.uint32), color=colour, side="double", **shadow)
        for prism in scene.prisms:
            name = f"/scene/prisms/{prism.name}"
            node = scene_api.add_icosphere(name, radius=max(prism.radius, _TARGET_RADIUS), color=_PRISM_COLOR,
                                           position=prism.centre, **shadow)
            if prism.moving:
                self.moving[prism.name] = node
                points = self._trajectory(prism)
                segments = np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)
                scene_api.add_line_segments(f"/scene/trajectories/{prism.name}", segments, colors=_PRISM_COLOR,
                                            thickness=1.5, thickness_units="screen")
        for target in scene:
            if scene.is_prism(target.name):
                continue
            scene_api.add_icosphere(f"/scene/targets/{target.name}", radius=_TARGET_RADIUS, color=_TARGET_COLOR,
                                    position=target.at(0.0), **shadow)

    @staticmethod
    def _textured(surface):
        import trimesh
        from PIL import Image

        uv = np.column_stack([surface.uv[:, 0], 1.0 - surface.uv[:, 1]])  # glTF rows run down, trimesh's up
        material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(texture_image(surface)))
        visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
        return trimesh.Trimesh(surface.vertices, surface.triangles, visual=visual, process=False)

    @staticmethod
    def _trajectory(prism) -> np.ndarray:
        trajectory = prism.trajectory
        if callable(trajectory):
            t = np.linspace(0.0, TRAJECTORY_WINDOW, TRAJECTORY_SAMPLES)
        else:
            t = np.linspace(float(trajectory[0][0]), float(trajectory[0][-1]), TRAJECTORY_SAMPLES)
        return np.asarray(prism.at(t), dtype=float)

    def update(self, t: float) -> None:
        """Move the moving prisms to where they are at time t (s)."""
        for name, node in self.moving.items():
            node.position = self.scene.prism(name).at(float(t))
