"""rtsceres side by side with its peers: the same work on both sides, agreement checked beside each time.

Run: .venv/bin/python benchmarks/bench_peers.py [--repeats 25] [--grid 405] [--only images ...]
(the peers: pip install '.[bench]'; a row whose peer is missing is skipped with the reason)

Rows, each a peer against rtsceres on the same input, best of `repeats` runs interleaved (rtsceres,
peer, rtsceres, peer, ...: a busy machine slows both alike), wall time and the process's CPU time
of that run beside it, the ratio peer / rtsceres (> 1: rtsceres is faster) and what was compared:
- ray casting: the 1,228,800 view rays of a 1280 x 960 camera (coherent) over a terrain of
  2 x grid^2 triangles (328,050 by default): ``RayScene.cast`` against Open3D's
  ``RaycastingScene.cast_rays`` (its thread count set to ours), embreex (one thread, as it runs) and
  trimesh's own numpy caster (one thread; timed on a subset, scaled per ray). Agreement: hit or
  miss, the same triangle, the largest difference of hit distance (the peers are single precision);
- depth image of a four-triangle scene (two quads), 1280 x 960: ``RayScene.depth_image`` (rays made
  in C++, 4 x 4 pixel packets, depth only) against Open3D's ``create_rays_pinhole`` + ``cast_rays``
  (its t_hit is the depth: its rays have unit z in the camera frame);
- scan of the terrain, 1000 x 1000 pointings: ``rtsceres.scan`` (EDM rays from the model, cast,
  points and intensities) against the same with numpy (the spherical model's EDM rays) and
  Open3D's ``cast_rays`` (its thread count set to ours). Agreement: hit or miss, the points, the
  intensities;
- BVH build of the terrain: ``RayScene(...)`` (build_quality "high", the default, and "low")
  against Open3D's ``add_triangles`` and its first cast (Open3D builds on the first query);
- images 1280 x 960: ``rtsceres.render`` (grey, traced in ray packets and shaded in C++) of a
  textured quad and of the terrain on one thread and on every core against pybullet's TinyRenderer
  (``getCameraImage``, one thread) with the same pinhole camera. Agreement: the pixels both call
  covered (the same pixels, compared one by one) and their depth, and our image against the numpy
  shading of refined casts;
- refinement of the paper's problem (the PLT 300's two sweeps, 26 parameters, method B, from the
  same perturbed start as bench_optimize.py): ``optimize`` (euler/fixed, analytic Jacobians, one
  thread) against scipy ``least_squares`` (trf, bounds, OpenBLAS pinned to one thread with
  threadpoolctl) and pyceres with the same residuals as a Python cost, both given the core's
  residuals and analytic Jacobian (``_core.refinement_residuals``).
  Agreement: the final cost and the parameters.
"""

from __future__ import annotations

import os

# One BLAS thread unless asked otherwise: the rows say how many threads each side used.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import rtsceres  # noqa: E402
from rtsceres import _core  # noqa: E402
from timing import cpu_description  # noqa: E402

#: Largest hit-distance difference counted as the same hit (m): a single-precision caster rounds
#: a 30-200 m distance to ~1e-5 m and its rays to ~1e-7 rad (2e-5 m at 200 m), well below 1 mm.
DISTANCE_TOLERANCE = 1e-3
#: The share of pixels that must agree for an image to count as the same one: pixels on a
#: silhouette edge may go either way between two rasterisation / ray conventions.
PIXEL_AGREEMENT = 0.995
#: Relative depth difference counted as the same surface in pybullet's images: its depth buffer,
#: read back with pybullet's formula far near / (far - (far - near) d), comes out shorter than the
#: ray-cast depth by about 1.2e-4 of the depth per metre (0.1% at 8 m, 0.35% at 30 m, measured on
#: this scene), so 2% holds the same surface to ~150 m; the terrain's far part lies beyond.
PEER_DEPTH_RELATIVE = 0.02
PEER_DEPTH_RANGE = 150.0  # m
#: Fitted points of two refinements of noise-free data count as the same fit within 1 um: both
#: converge to the truth to ~1e-7 m or better (each stops at its own tolerance), and the start is
#: millimetres away.
FIT_TOLERANCE = 1e-6
#: Seconds each timed call waits first: a library's worker threads (Open3D's, Embree's, BLAS's)
#: keep spinning for a while after a parallel call, and a call timed meanwhile shares its core
#: with them (our one-thread cast took 110-120 ms right after Open3D's, 63-85 ms elsewhere).
SETTLE = 0.05
#: Pointings a side of the scan row's grid (1,000,000 EDM rays over the terrain, the same as
#: bench_render.py's scan).
SCAN_SIDE = 1000
#: Rays trimesh's numpy caster is timed on (it takes milliseconds a ray on this mesh).
TRIMESH_RAYS = 256

ROWS = []


def machine() -> str:
    return (f"{cpu_description()}, {os.cpu_count()} cores; Python {platform.python_version()}, numpy {np.__version__}; "
            f"load average {os.getloadavg()[0]:.1f}; {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC")


def interleaved(contenders: dict, repeats: int) -> dict:
    """Best wall time of `repeats` runs of each contender, run in turn, after one untimed run of
    each (the first call of a process pays for its first-touch pages and lazily built tables:
    in one run the first row's casts took 120 ms where the same casts took 85 ms a row later);
    (wall, cpu, result) by name."""
    for fn in contenders.values():
        fn()
    best = {}
    for _ in range(repeats):
        for name, fn in contenders.items():
            time.sleep(SETTLE)
            c0, t0 = time.process_time(), time.perf_counter()
            result = fn()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            if name not in best or wall < best[name][0]:
                best[name] = (wall, cpu, result)
    return best


def row(task: str, peer: str, threads: str, ours, theirs, agreement: str, scale: float = 1.0) -> None:
    """One table row: `ours`, `theirs` (wall, cpu, ...) of the same work; `scale` multiplies the peer's time."""
    ROWS.append((task, peer, threads, ours[0], ours[1], theirs[0] * scale, theirs[1] * scale, agreement))
    print(f"  {task:26s} {peer:22s} {threads:>3s}  rtsceres {1e3 * ours[0]:8.1f} ms (cpu {1e3 * ours[1]:8.1f})  "
          f"peer {1e3 * theirs[0] * scale:8.1f} ms (cpu {1e3 * theirs[1] * scale:8.1f})  "
          f"x{theirs[0] * scale / ours[0]:5.2f}  {agreement}", flush=True)


def skip(task: str, peer: str, reason: str) -> None:
    print(f"  {task:26s} {peer:22s} skipped: {reason}", flush=True)


#: System libraries Open3D's wheel loads without shipping them (its pybind module's ldd), and the
#: Debian package of each; a fresh Debian 12 lacks libusb-1.0-0 even after scripts/setup.sh.
SYSTEM_LIBRARIES = {"libusb-1.0.so": "libusb-1.0-0", "libudev.so": "libudev1", "libGL.so": "libgl1",
                    "libEGL.so": "libegl1", "libX11.so": "libx11-6"}


def unavailable(peers: str, error: ImportError) -> str:
    """Why a peer's row is skipped: not installed, or installed but its import failed (a wheel
    that needs a system library, named with the Debian package that has it)."""
    if isinstance(error, ModuleNotFoundError):
        return f"{peers} not installed ({error}; pip install '.[bench]')"
    hints = [f"apt-get install {package}" for library, package in SYSTEM_LIBRARIES.items() if library in str(error)]
    return f"{peers} installed but does not import ({error})" + (f"; {', '.join(hints)}" if hints else "")


def terrain(n, half=200.0):
    """A rolling ground surface of 2 n^2 triangles, 1.6 m below the instrument's axes."""
    g = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(g, g)
    z = -1.6 + 0.8 * np.sin(x / 17.0) * np.cos(y / 23.0)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 2, i.ravel() + n + 1
    return vertices, np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])


def hit_agreement(distance, triangle, peer_distance, peer_triangle) -> str:
    """How far a peer's first hits agree with ours: hit or miss, triangle, distance."""
    ours_hit, peer_hit = np.isfinite(distance), np.isfinite(peer_distance)
    both = ours_hit & peer_hit
    same_triangle = np.mean(triangle[both] == peer_triangle[both]) if both.any() else 1.0
    dd = np.abs(distance[both] - peer_distance[both]).max() if both.any() else 0.0
    verdict = "agree" if (np.mean(ours_hit == peer_hit) > 0.9999 and same_triangle > 0.999
                          and dd < DISTANCE_TOLERANCE) else "DIFFER"
    return (f"{verdict}: hit/miss same {100 * np.mean(ours_hit == peer_hit):.3f}%, triangle same "
            f"{100 * same_triangle:.3f}%, max |dt| {dd:.1e} m")


def camera_setup():
    """The spherical model with a 1280 x 960 pinhole camera (no lens distortion: every peer has that
    camera too), aimed down at the terrain 30 m away."""
    camera = _core.CameraIntrinsics(fu=2600.0, fv=2600.0, cu=639.5, cv=479.5, skew=0.0, width=1280, height=960)
    model = _core.KinematicModel.spherical(camera)
    aim = model.aim((0.0, 30.0, -1.6))
    return model, float(aim.phi), float(aim.theta), camera


def view_rays(model, phi, theta, camera):
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(float)
    centre = model.backproject(phi, theta, 0.0, 0.0, 0.0)
    directions = (model.backproject(phi, theta, u, v, 1.0) - centre).reshape(-1, 3)
    return np.broadcast_to(centre, directions.shape).copy(), directions


def bench_ray_casting(vertices, triangles, origins, directions, repeats, cores):
    print(f"\nray casting: {len(origins):,} coherent view rays over {len(triangles):,} triangles")
    scene = _core.RayScene([(vertices, triangles)])
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    o32, d32 = origins.astype(np.float32), unit.astype(np.float32)
    try:
        import open3d as o3d

        o3d_scene = o3d.t.geometry.RaycastingScene()
        o3d_scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                                o3d.core.Tensor(triangles.astype(np.uint32)))
        rays = o3d.core.Tensor(np.hstack([o32, d32]))
        for threads in sorted({1, cores}):
            best = interleaved({"ours": lambda: scene.cast(origins, directions, threads),
                                "peer": lambda: o3d_scene.cast_rays(rays, nthreads=threads)}, repeats)
            ours, peer = best["ours"][2], best["peer"][2]
            row("ray casting", "open3d cast_rays", str(threads), best["ours"], best["peer"],
                hit_agreement(ours[0], ours[2], peer["t_hit"].numpy(),
                              peer["primitive_ids"].numpy().astype(np.int64)))
    except ImportError as e:
        skip("ray casting", "open3d cast_rays", unavailable("open3d", e))
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        e_scene = rtcore_scene.EmbreeScene()
        TriangleMesh(e_scene, vertices.astype(np.float32)[triangles])
        best = interleaved({"ours": lambda: scene.cast(origins, directions, 1),
                            "peer": lambda: e_scene.run(o32, d32, output=1)}, repeats)
        ours, peer = best["ours"][2], best["peer"][2]
        peer_t = np.where(peer["geomID"] >= 0, peer["tfar"], np.inf).astype(float)
        row("ray casting", "embreex", "1", best["ours"], best["peer"],
            hit_agreement(ours[0], ours[2], peer_t, peer["primID"].astype(np.int64)))
    except ImportError as e:
        skip("ray casting", "embreex", unavailable("embreex", e))
    try:
        import trimesh
        from trimesh.ray.ray_triangle import RayMeshIntersector

        caster = RayMeshIntersector(trimesh.Trimesh(vertices, triangles, process=False))
        pick = np.linspace(0, len(origins) - 1, TRIMESH_RAYS).astype(int)

        def peer():
            return caster.intersects_location(origins[pick], unit[pick], multiple_hits=False)

        best = interleaved({"ours": lambda: scene.cast(origins, directions, 1), "peer": peer}, max(1, repeats // 2))
        ours = best["ours"][2]
        locations, index_ray, index_tri = best["peer"][2]
        peer_t = np.full(len(pick), np.inf)
        peer_tri = np.full(len(pick), -1)
        peer_t[index_ray] = np.linalg.norm(locations - origins[pick][index_ray], axis=1)
        peer_tri[index_ray] = index_tri
        row("ray casting", f"trimesh (per ray, {TRIMESH_RAYS} rays)", "1", best["ours"], best["peer"],
            hit_agreement(ours[0][pick], ours[2][pick], peer_t, peer_tri), scale=len(origins) / len(pick))
    except ImportError as e:
        skip("ray casting", "trimesh", unavailable("trimesh", e))
    return scene


def four_triangles():
    """Two quads: a board 8 m ahead of the camera and a wall behind it (4 triangles)."""
    vertices = np.array([[-1.1, 8.0, 0.9], [1.1, 8.0, 0.9], [1.1, 8.0, -0.9], [-1.1, 8.0, -0.9],
                         [-6.0, 12.0, 4.0], [6.0, 12.0, 4.0], [6.0, 12.0, -4.0], [-6.0, 12.0, -4.0]])
    return vertices, np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])


def bench_depth(model, camera, repeats, cores):
    vertices, triangles = four_triangles()
    aim = model.aim((0.0, 8.0, 0.0))
    phi, theta = float(aim.phi), float(aim.theta)
    w, h = camera.width, camera.height
    print(f"\ndepth image {w} x {h} of a four-triangle scene")
    scene = _core.RayScene([(vertices, triangles)])

    def ours_depth(threads):
        return scene.depth_image(model, phi, theta, "cam", w, h, threads=threads)[0]

    try:
        import open3d as o3d
    except ImportError as e:
        skip("depth image", "open3d", unavailable("open3d", e))
        return
    o3d_scene = o3d.t.geometry.RaycastingScene()
    o3d_scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))
    pose = model.tool_pose("cam", phi, theta)
    # Open3D's pinhole rays pass through pixel (column + 1/2, row + 1/2); ours through (column, row).
    K = o3d.core.Tensor([[camera.fu, 0.0, camera.cu + 0.5], [0.0, camera.fv, camera.cv + 0.5], [0.0, 0.0, 1.0]])
    extrinsic = o3d.core.Tensor(np.linalg.inv(pose))

    def peer_depth(threads):
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(K, extrinsic, w, h)
        return o3d_scene.cast_rays(rays, nthreads=threads)["t_hit"].numpy()

    for threads in sorted({1, cores}):
        best = interleaved({"ours": lambda: ours_depth(threads), "peer": lambda: peer_depth(threads)}, repeats)
        a, b = best["ours"][2], best["peer"][2]
        both = np.isfinite(a) & np.isfinite(b)
        same = np.mean(np.isfinite(a) == np.isfinite(b))
        dd = np.abs(a[both] - b[both]).max()
        verdict = "agree" if same >= PIXEL_AGREEMENT and dd < DISTANCE_TOLERANCE else "DIFFER"
        row("depth image, 4 triangles", "open3d", str(threads), best["ours"], best["peer"],
            f"{verdict}: pixels covered alike {100 * same:.3f}%, max |d depth| {dd:.1e} m")


def bench_scan(model, vertices, triangles, repeats, cores):
    """``rtsceres.scan`` (EDM rays from the model, cast, points, intensity) against the same scan
    made with numpy and Open3D: the spherical model's EDM ray of (phi, theta) runs from the origin
    along (sin theta sin phi, sin theta cos phi, cos theta), cast by ``cast_rays``, the point
    t d and the intensity reflectivity |n . d|."""
    m = SCAN_SIDE
    centre = model.aim((0.0, 30.0, -1.6))
    phi = float(centre.phi) + np.linspace(-0.6, 0.6, m)[:, None]
    theta = float(centre.theta) + np.linspace(-0.3, 0.3, m)
    print(f"\nscan of {m} x {m} pointings of the terrain")
    try:
        import open3d as o3d
    except ImportError as e:
        skip("scan", "numpy + open3d", unavailable("open3d", e))
        return
    scene = rtsceres.Scene()
    scene.add_mesh("terrain", vertices, triangles)
    reflectivity = scene.surfaces[0].reflectivity
    o3d_scene = o3d.t.geometry.RaycastingScene()
    o3d_scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))

    def peer(threads):
        p, t = np.broadcast_arrays(phi, theta)
        sin_t = np.sin(t)
        d = np.stack([sin_t * np.sin(p), sin_t * np.cos(p), np.cos(t)], axis=-1).reshape(-1, 3)
        hits = o3d_scene.cast_rays(o3d.core.Tensor(np.hstack([np.zeros_like(d), d]).astype(np.float32)),
                                   nthreads=threads)
        distance = hits["t_hit"].numpy().astype(float)
        hit = np.isfinite(distance)
        points = np.where(hit[:, None], d * distance[:, None], np.nan)
        cosine = np.abs(np.sum(hits["primitive_normals"].numpy() * d, axis=1))
        return distance.reshape(m, m), points.reshape(m, m, 3), np.where(hit, reflectivity * cosine, 0.0).reshape(m, m)

    for threads in sorted({1, cores}):
        best = interleaved({"ours": lambda: rtsceres.scan(model, phi, theta, scene, threads=threads),
                            "peer": lambda: peer(threads)}, repeats)
        ours, (distance, points, intensity) = best["ours"][2], best["peer"][2]
        both = np.isfinite(ours.distance) & np.isfinite(distance)
        same = np.mean(np.isfinite(ours.distance) == np.isfinite(distance))
        dp = np.abs(ours.points[both] - points[both]).max()
        di = np.abs(ours.intensity[both] - intensity[both]).max()
        verdict = "agree" if same >= PIXEL_AGREEMENT and dp < DISTANCE_TOLERANCE else "DIFFER"
        row("scan", "numpy + open3d", str(threads), best["ours"], best["peer"],
            f"{verdict}: hit/miss same {100 * same:.3f}%, max |d point| {dp:.1e} m, max |d intensity| {di:.1e}")


def bench_build(vertices, triangles, repeats, cores):
    print(f"\nBVH build of {len(triangles):,} triangles")
    try:
        import open3d as o3d
    except ImportError as e:
        skip("BVH build", "open3d", unavailable("open3d", e))
        return
    ray = o3d.core.Tensor(np.array([[0.0, 0.0, 10.0, 0.0, 0.0, -1.0]], dtype=np.float32))

    def peer():
        s = o3d.t.geometry.RaycastingScene(nthreads=cores)
        s.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))
        return s.cast_rays(ray)["t_hit"].numpy()[0]

    for quality in ("high", "low"):
        def ours():
            s = _core.RayScene([(vertices, triangles)], build_quality=quality)
            return s.cast(np.array([[0.0, 0.0, 10.0]]), np.array([[0.0, 0.0, -1.0]]), 1)[0][0]

        best = interleaved({"ours": ours, "peer": peer}, repeats)
        dd = abs(best["ours"][2] - best["peer"][2])
        row(f"BVH build ({quality})", "open3d", str(cores), best["ours"], best["peer"],
            f"{'agree' if dd < DISTANCE_TOLERANCE else 'DIFFER'}: the first cast's distance differs by {dd:.1e} m")


def gl_matrices(pose, camera, near, far):
    """pybullet's view and projection matrices (column-major, OpenGL) of the pinhole camera at `pose`:
    the eye looks along -z with y up where ours looks along z with y down; pixel (column, row) of
    ours is the centre (column + 1/2, row + 1/2) of a rasterised pixel, rows from the top."""
    view = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.linalg.inv(pose)
    w, h = camera.width, camera.height
    proj = np.zeros((4, 4))
    proj[0, 0], proj[0, 2] = 2.0 * camera.fu / w, 1.0 - 2.0 * (camera.cu + 0.5) / w
    proj[1, 1], proj[1, 2] = 2.0 * camera.fv / h, 1.0 - 2.0 * (camera.cv + 0.5) / h
    proj[2, 2], proj[2, 3], proj[3, 2] = -(far + near) / (far - near), -2.0 * far * near / (far - near), -1.0
    return view.T.ravel().tolist(), proj.T.ravel().tolist()


def write_obj(path, vertices, triangles, uv=None):
    with open(path, "w") as f:
        f.write("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in vertices))
        if uv is not None:
            f.write("".join(f"vt {s:.9g} {t:.9g}\n" for s, t in uv))
            f.write("".join(f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}\n" for a, b, c in triangles))
        else:
            f.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in triangles))


def numpy_shading_gap(result, render):
    """How far the image of `render` (traced in packets and shaded in C++) is from the numpy shading
    of the refined casts of the same scene, the reference it replaces (rendered once more with the
    C++ shading switched off, which takes the refined path)."""
    from rtsceres.scene import rendering

    table = rendering._grey_table
    rendering._grey_table = lambda surfaces: None
    try:
        reference = render()
    finally:
        rendering._grey_table = table
    gap = float(np.max(np.abs(result.image - reference.image)))
    same = np.array_equal(result.to_uint(8), reference.to_uint(8))
    return f"image vs the numpy shading: max |d| {gap:.1e}, 8-bit images {'equal' if same else 'DIFFER'}"


def bench_images(model, camera, vertices, triangles, repeats, cores):
    print(f"\nimages {camera.width} x {camera.height}, one thread and {cores}")
    try:
        import pybullet as pb
    except ImportError as e:
        skip("image", "pybullet TinyRenderer", unavailable("pybullet", e))
        return
    near, far = 5.0, 1000.0
    quad_aim = model.aim((0.0, 8.0, 0.0))
    board = np.array([[-1.1, 8.0, 0.9], [1.1, 8.0, 0.9], [1.1, 8.0, -0.9], [-1.1, 8.0, -0.9]])
    with tempfile.TemporaryDirectory() as tmp:
        texture_file = os.path.join(tmp, "checker.png")
        checker = (np.indices((224, 288)).sum(axis=0) // 32 % 2 * 255).astype(np.uint8)
        from rtsceres.scene.png import write_png
        from rtsceres.scene.textures import ImageTexture

        write_png(texture_file, checker)
        cases = []
        quad = rtsceres.Scene()
        quad.add_mesh("board", board, np.array([[0, 1, 2], [0, 2, 3]]), uv=np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]),
                      texture=ImageTexture(checker))
        # pybullet draws front faces only: the quad's triangles wound to face the camera.
        write_obj(os.path.join(tmp, "quad.obj"), board, [[0, 2, 1], [0, 3, 2]], [[0, 1], [1, 1], [1, 0], [0, 0]])
        cases.append(("image, textured quad", quad, os.path.join(tmp, "quad.obj"), texture_file, quad_aim))
        land = rtsceres.Scene()
        land.add_mesh("terrain", vertices, triangles)
        write_obj(os.path.join(tmp, "terrain.obj"), vertices, triangles)
        cases.append((f"image, {len(triangles) // 1000}k-triangle mesh", land, os.path.join(tmp, "terrain.obj"), None,
                      model.aim((0.0, 30.0, -1.6))))
        for task, scene, obj, texture, aim in cases:
            phi, theta = float(aim.phi), float(aim.theta)
            client = pb.connect(pb.DIRECT)
            shape = pb.createVisualShape(pb.GEOM_MESH, fileName=obj, physicsClientId=client)
            body = pb.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=client)
            if texture:
                pb.changeVisualShape(body, -1, textureUniqueId=pb.loadTexture(texture, physicsClientId=client),
                                     physicsClientId=client)
            view, proj = gl_matrices(model.tool_pose("cam", phi, theta), camera, near, far)

            def peer():
                return pb.getCameraImage(camera.width, camera.height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                         physicsClientId=client)

            def ours():
                return rtsceres.render(model, phi, theta, scene, threads=1)

            def ours_all():
                return rtsceres.render(model, phi, theta, scene, threads=cores)

            best = interleaved({"ours": ours, "ours_all": ours_all, "peer": peer}, repeats)
            pb.disconnect(client)
            result = best["ours"][2]
            _, _, _, depth_buffer, segmentation = best["peer"][2]
            depth_buffer = np.reshape(depth_buffer, (camera.height, camera.width))
            covered = np.reshape(segmentation, (camera.height, camera.width)) >= 0
            peer_depth = far * near / (far - (far - near) * depth_buffer)
            same = np.mean(covered == (result.hit >= 0))
            both = covered & (result.hit >= 0)
            close = (np.mean(np.abs(peer_depth[both] - result.depth[both]) < PEER_DEPTH_RELATIVE * result.depth[both])
                     if both.any() else 0.0)
            near_both = both & (result.depth < PEER_DEPTH_RANGE)
            close_near = (np.mean(np.abs(peer_depth[near_both] - result.depth[near_both])
                                  < PEER_DEPTH_RELATIVE * result.depth[near_both]) if near_both.any() else 1.0)
            verdict = "agree" if same >= PIXEL_AGREEMENT and close_near >= PIXEL_AGREEMENT else "DIFFER"
            shading = numpy_shading_gap(result, ours)
            agreement = (f"{verdict}: pixels covered alike {100 * same:.2f}%, depth within 2% at {100 * close:.2f}% "
                         f"({100 * close_near:.2f}% of those nearer than {PEER_DEPTH_RANGE:.0f} m); {shading}")
            row(task, "pybullet TinyRenderer", "1", best["ours"], best["peer"], agreement)
            if cores > 1:   # TinyRenderer has one thread: the same peer time against ours on every core
                same_image = np.array_equal(best["ours_all"][2].image, result.image)
                row(task, "pybullet TinyRenderer (1)", str(cores), best["ours_all"], best["peer"],
                    f"image {'equal' if same_image else 'DIFFERS'} to the one-thread render's")


def bench_refinement(repeats):
    """The paper's refinement (26 parameters, method B, the PLT 300's two sweeps) from the same start."""
    import warnings

    try:  # bench_optimize.py's numpy residuals need scipy (its other contenders import it)
        from bench_optimize import NumpyResiduals, bounds_of, model_to_vector, perturbed
    except ImportError as e:
        skip("refinement", "scipy least_squares, pyceres", unavailable("scipy", e))
        return
    from rtsceres.calibration.acquisition import record
    from rtsceres.calibration.optimization import observations_from_recording, optimize

    driver = rtsceres.VirtualRTS.preset("plt300")
    start = perturbed(driver.truth)
    rec = record(driver)
    fit = NumpyResiduals(observations_from_recording(rec), sorted(start.tools))
    x0 = model_to_vector(start)
    lb, ub = bounds_of(x0)
    print(f"\nrefinement: {fit.n} points, 26 parameters, from the same start (one thread each)")

    def ours():
        return optimize(start, rec, rotations="manifold", gauge="fixed", sensors="none", num_threads=1)

    def agreement(x_peer, x_ours):
        # The same fit: the fitted points (not the parameters, which a gauge or an angle's 2 pi may
        # tell apart) coincide, and both fit the noise-free data.
        cost_ours, cost_peer = (0.5 * float(fit.residuals(x) @ fit.residuals(x)) for x in (x_ours, x_peer))
        gap = float(np.max(np.linalg.norm(fit.points(x_peer) - fit.points(x_ours), axis=1)))
        worst = max(float(np.max(fit.distances(x))) for x in (x_ours, x_peer))
        verdict = "agree" if gap < FIT_TOLERANCE and worst < FIT_TOLERANCE else "DIFFER"
        return (f"{verdict}: fitted points {gap:.1e} m apart, largest residual {worst:.1e} m; final cost "
                f"{cost_ours:.1e} (rtsceres), {cost_peer:.1e} m^2")

    # The core's residuals and analytic Jacobian by the same 26 parameters (eq. 99, Euler angles,
    # every parameter free, tools in name order), at the peer's iterate x; one call gives both.
    obs = observations_from_recording(rec)
    fields = dict(rotations="euler", gauge="free", sensors="none", parameters=None)
    names = _core.refinement_residuals(start, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                                       **fields)["parameter_names"]
    assert len(names) == 26 and names[:3] == ["base.alpha", "base.beta", "base.gamma"], names

    def core_residuals(x):
        out = _core.refinement_residuals(start, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                                         **dict(fields, parameters=x))
        return out["residuals"], out["jacobian"]

    try:
        from scipy.optimize import least_squares
        from threadpoolctl import threadpool_limits
    except ImportError as e:
        skip("refinement", "scipy least_squares", unavailable("scipy or threadpoolctl", e))
    else:
        def peer():
            last = {}

            def evaluate(x):  # least_squares asks for fun(x) and then jac(x) at the same x
                if "x" not in last or not np.array_equal(last["x"], x):
                    last["x"], (last["r"], last["J"]) = x.copy(), core_residuals(x)
                return last

            with threadpool_limits(limits=1), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return least_squares(lambda x: evaluate(x)["r"], x0, jac=lambda x: evaluate(x)["J"], bounds=(lb, ub),
                                     method="trf", x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=2000)

        best = interleaved({"ours": ours, "peer": peer}, repeats)
        row("refinement", "scipy least_squares", "1", best["ours"], best["peer"],
            agreement(best["peer"][2].x, model_to_vector(best["ours"][2].model)) +
            f" (trf, the core's analytic Jacobian; {best['peer'][2].nfev} evaluations)")
    try:
        import pyceres
    except ImportError as e:
        skip("refinement", "pyceres (Python cost)", unavailable("pyceres", e))
        return

    class Residuals(pyceres.CostFunction):
        """All residuals in one block, residuals and analytic Jacobian from the core."""

        def __init__(self):
            super().__init__()
            self.set_num_residuals(3 * fit.n)
            self.set_parameter_block_sizes([26])

        def Evaluate(self, parameters, residuals, jacobians):
            r, J = core_residuals(np.array(parameters[0]))
            residuals[:] = r
            if jacobians is not None and jacobians[0] is not None:
                jacobians[0][:] = J.ravel()
            return True

    def peer_ceres():
        x = x0.copy()
        problem = pyceres.Problem()
        problem.add_residual_block(Residuals(), None, [x])
        for k in range(26):
            problem.set_parameter_lower_bound(x, k, lb[k])
            problem.set_parameter_upper_bound(x, k, ub[k])
        options = pyceres.SolverOptions()
        options.num_threads = 1
        options.linear_solver_type = pyceres.LinearSolverType.DENSE_QR
        options.function_tolerance = options.gradient_tolerance = options.parameter_tolerance = 1e-15
        options.max_num_iterations = 200
        summary = pyceres.SolverSummary()
        pyceres.solve(options, problem, summary)
        return x

    best = interleaved({"ours": ours, "peer": peer_ceres}, repeats)
    row("refinement", "pyceres (Python cost)", "1", best["ours"], best["peer"],
        agreement(best["peer"][2], model_to_vector(best["ours"][2].model)) + " (the core's analytic Jacobian)")


#: The groups of rows, for --only.
GROUPS = ("rays", "depth", "scan", "build", "images", "refinement")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # 25: a shared VM has slow spells of seconds that slow short vector-dense calls more than the
    # peers' long scalar ones; best of 25 interleaved spans 5-10 s a row, so each side gets its quiet
    # spell (best of 9 gave one-thread ray-casting ratios of 2.13-3.04 in three runs of one build).
    parser.add_argument("--repeats", type=int, default=25)
    parser.add_argument("--grid", type=int, default=405, help="terrain cells per side (2 grid^2 triangles)")
    parser.add_argument("--only", choices=GROUPS, action="append",
                        help="run only these groups of rows (repeatable; default: all)")
    args = parser.parse_args()
    groups = set(args.only or GROUPS)
    cores = os.cpu_count() or 1
    print(f"machine: {machine()}\nbest of {args.repeats} interleaved runs; ratio = peer time / rtsceres time")
    model, phi, theta, camera = camera_setup()
    vertices, triangles = terrain(args.grid)
    if "rays" in groups:
        origins, directions = view_rays(model, phi, theta, camera)
        bench_ray_casting(vertices, triangles, origins, directions, args.repeats, cores)
    if "depth" in groups:
        bench_depth(model, camera, args.repeats, cores)
    if "scan" in groups:
        bench_scan(model, vertices, triangles, args.repeats, cores)
    if "build" in groups:
        bench_build(vertices, triangles, args.repeats, cores)
    if "images" in groups:
        bench_images(model, camera, vertices, triangles, max(1, args.repeats // 2), cores)
    if "refinement" in groups:
        bench_refinement(args.repeats)
    print("\n| task | peer | threads | rtsceres wall (cpu) ms | peer wall (cpu) ms | peer / rtsceres | agreement |")
    print("|---|---|---|---|---|---|---|")
    for task, peer, threads, w0, c0, w1, c1, agreement in ROWS:
        print(f"| {task} | {peer} | {threads} | {1e3 * w0:.1f} ({1e3 * c0:.1f}) | {1e3 * w1:.1f} ({1e3 * c1:.1f}) | "
              f"{w1 / w0:.2f} | {agreement} |")


if __name__ == "__main__":
    main()
