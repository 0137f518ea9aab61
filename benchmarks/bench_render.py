"""Ray casting, rendering and scanning speed: rays/s of the Embree caster, images and scan points/s.

Run: .venv/bin/python benchmarks/bench_render.py [--repeats 5] [--grid 400]

Scene: a checkerboard 8 m in front of the plt300 preset's camera (1280 x 960 px) and a terrain of
2 x grid^2 triangles (default 320,000) around the instrument, so that the BVH is not trivial.
Reported, median wall time over repeats:
- ``RayScene.cast`` alone on the 1,228,800 view rays of one image (coherent) and on as many rays
  in random directions (incoherent), on 1 thread and on every core: rays/s per core (the goal:
  >= 5 M rays/s per core);
- in the same run, a numpy ray-plane intersection of the same view rays with the board's plane
  only (one plane, no BVH, no hit ids): the floor a vectorised numpy caster could not go below;
- ``render`` end to end at 1 sample (view rays made and cast in C++, texture lookup in numpy):
  the goal is < 0.25 s for the image, with its rays/s; the baseline, measured in the same run, is
  the numpy path render took before (``backproject`` of every pixel, ``RayScene.cast`` of those
  rays, barycentric texture lookup in numpy), and the ratio between them; then the same render
  lit (sun + headlight) and in colour;
- ``scan`` end to end of a 1000 x 1000 grid of pointings (the goal: >= 1 M scan points/s), beside
  the cast alone of the same rays given as arrays;
- memory: the peak resident memory a one-sample render adds (VmHWM after minus VmRSS before,
  each size in a fresh process) for images of 0.08 to 4.9 Mpx, per pixel: constant bytes per
  pixel is memory linear in the image.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import rtsceres  # noqa: E402
from timing import cpu_description, median_time  # noqa: E402


def terrain(n, half=200.0):
    """A rolling ground surface of 2 n^2 triangles, 1.6 m below the instrument's axes."""
    g = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(g, g)
    z = -1.6 + 0.8 * np.sin(x / 17.0) * np.cos(y / 23.0)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 2, i.ravel() + n + 1
    return vertices, np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])


# Run in a fresh interpreter per size: builds the board scene, then renders one image of the
# given size; prints the resident memory before and the peak after, in kB (/proc/self/status).
_MEMORY_CHILD = """
import sys, numpy as np, rtsceres
def status(key):
    return int(next(l for l in open('/proc/self/status') if l.startswith(key)).split()[1])
w, h = int(sys.argv[1]), int(sys.argv[2])
model = rtsceres.VirtualRTS.preset('plt300').truth
scene = rtsceres.Scene()
scene.add_quad('board', np.array([-1.1, 8.0, 2.7]), np.array([2.25, 0, 0]), np.array([0, 0, -1.75]),
               texture=rtsceres.Checkerboard(9, 7))
aim = model.aim_pixel((0.0, 8.0, 1.8), u=640.0, v=300.0)
rtsceres.render(model, aim.phi, aim.theta, scene, size=(64, 48))  # warm: imports, BVH, first allocations
before = status('VmRSS:')
rtsceres.render(model, aim.phi, aim.theta, scene, size=(w, h))
print(before, status('VmHWM:'))
"""


def render_memory():
    print("\nmemory of one render (1 sample), each size in a fresh process:")
    for w, h in ((320, 240), (640, 480), (1280, 960), (2560, 1920)):
        out = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(w), str(h)], capture_output=True, text=True,
                             check=True).stdout.split()
        extra = (int(out[1]) - int(out[0])) * 1024
        print(f"  {w} x {h}: {extra / 2**20:7.1f} MiB peak above the set-up, {extra / (w * h):6.0f} bytes per pixel")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--grid", type=int, default=400, help="terrain cells per side")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(f"machine: {cpu_description()}, {cores} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}; load average {os.getloadavg()[0]:.1f} (other work on the cores slows "
          f"every timing below alike); medians of {args.repeats} repeats")

    model = rtsceres.VirtualRTS.preset("plt300").truth
    cam = model.cameras["cam"]
    w, h = cam.width, cam.height
    scene = rtsceres.Scene()
    origin, u_edge, v_edge = np.array([-1.1, 8.0, 2.7]), np.array([2.25, 0, 0]), np.array([0, 0, -1.75])
    scene.add_quad("board", origin, u_edge, v_edge, texture=rtsceres.Checkerboard(9, 7))
    vertices, triangles = terrain(args.grid)
    scene.add_mesh("terrain", vertices, triangles)
    t0 = time.perf_counter()
    rays = scene.ray_scene()
    print(f"scene: {rays.triangle_count:,} triangles, BVH built in {time.perf_counter() - t0:.3f} s")

    aim = model.aim_pixel((0.0, 8.0, 1.8), u=640.0, v=300.0)   # board and terrain in view
    v, u = np.mgrid[0:h, 0:w].astype(float)
    centre = model.backproject(aim.phi, aim.theta, 0.0, 0.0, 0.0)
    directions = (model.backproject(aim.phi, aim.theta, u, v, 1.0) - centre).reshape(-1, 3)
    origins = np.broadcast_to(centre, directions.shape).copy()
    n = len(directions)
    rng = np.random.default_rng(0)
    random_dirs = rng.normal(size=(n, 3))

    print(f"\nRayScene.cast, {n:,} rays (a {w} x {h} image):")
    for label, dirs in (("view rays (coherent)", directions), ("random directions", random_dirs)):
        for threads in sorted({1, cores}):
            t = median_time(lambda: rays.cast(origins, dirs, threads), args.repeats)
            print(f"  {label:22s} {threads} thread(s): {t:.3f} s  {n / t / 1e6:6.1f} M rays/s  "
                  f"{n / t / threads / 1e6:6.1f} M rays/s per core")
    normal = np.cross(u_edge, v_edge)

    def numpy_plane():
        d = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
        return ((origin - origins) @ normal) / (d @ normal)

    t_np = median_time(numpy_plane, args.repeats)
    t_c1 = median_time(lambda: rays.cast(origins, directions, 1), args.repeats)
    print(f"  numpy ray-plane (one plane only) 1 thread: {t_np:.3f} s  {n / t_np / 1e6:6.1f} M rays/s; "
          f"Embree + refinement against {rays.triangle_count:,} triangles is {t_np / t_c1:.2f}x its speed")

    def numpy_path_render():
        """The baseline: rays from backproject in numpy, cast from Python, shaded per surface."""
        ray = model.backproject(aim.phi, aim.theta, u, v, 1.0) - centre
        hits = rays.cast(np.broadcast_to(centre, (n, 3)), ray.reshape(-1, 3), 0)
        hit, triangle, barycentric = hits[1].reshape(h, w), hits[2].reshape(h, w), hits[3].reshape(h, w, 2)
        image = np.zeros((h, w))
        for i, surface in enumerate(scene.surfaces):
            mask = hit == i
            image[mask] = surface.shade(triangle[mask], barycentric[mask])
        return np.clip(image, 0.0, 1.0)

    print(f"\nrender {w} x {h}, 1 sample ({n:,} rays):")
    t_base = median_time(numpy_path_render, args.repeats)
    t_bp = median_time(lambda: model.backproject(aim.phi, aim.theta, u, v, 1.0), args.repeats)
    print(f"  baseline, the numpy path (backproject + cast + numpy shading), every core: {t_base:.3f} s  "
          f"{n / t_base / 1e6:.1f} M rays/s (of which backproject of every pixel: {t_bp:.3f} s)")
    for threads in sorted({1, cores}):
        t = median_time(lambda: rtsceres.render(model, aim.phi, aim.theta, scene, threads=threads), args.repeats)
        print(f"  render, {threads} thread(s): {t:.3f} s  {n / t / 1e6:.1f} M rays/s  "
              f"({t_base / t:.1f}x the baseline; goal < 0.25 s)")
    lighting = rtsceres.Lighting.from_sun(np.radians(135.0), np.radians(40.0), headlight=0.3)
    t_lit = median_time(lambda: rtsceres.render(model, aim.phi, aim.theta, scene, lighting=lighting), args.repeats)
    t_rgb = median_time(lambda: rtsceres.render(model, aim.phi, aim.theta, scene, color=True), args.repeats)
    print(f"  lit (sun + headlight): {t_lit:.3f} s; colour (H, W, 3): {t_rgb:.3f} s")
    t4 = median_time(lambda: rtsceres.render(model, aim.phi, aim.theta, scene, samples=4), max(1, args.repeats // 2))
    print(f"  4 samples, every core: {t4:.3f} s  {4 * n / t4 / 1e6:.1f} M rays/s")

    m = 1000
    centre_dir = model.aim((0.0, 30.0, -1.6))
    phi = centre_dir.phi + np.linspace(-0.6, 0.6, m)[:, None]
    theta = centre_dir.theta + np.linspace(-0.3, 0.3, m)
    print(f"\nscan {m} x {m} pointings of the terrain:")
    for threads in sorted({1, cores}):
        t = median_time(lambda: rtsceres.scan(model, phi, theta, scene, threads=threads), max(1, args.repeats // 2))
        print(f"  {threads} thread(s): {t:.3f} s  {m * m / t / 1e6:.2f} M points/s")
    # the baseline: the same EDM rays given as arrays to the caster (no poses, points or intensities)
    poses = model.tool_pose("edm", *np.broadcast_arrays(phi, theta))
    origins, directions = poses[..., :3, 3].reshape(-1, 3).copy(), poses[..., :3, 2].reshape(-1, 3).copy()
    t_cast = median_time(lambda: rtsceres.scene.ray_casting.cast(scene, origins, directions, threads=1), max(1, args.repeats // 2))
    print(f"  the cast alone of the same rays as arrays, 1 thread: {t_cast:.3f} s (consecutive rays step in elevation)")
    render_memory()


if __name__ == "__main__":
    main()
