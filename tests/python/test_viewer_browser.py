"""The live view in a real browser: Debian's chromium, headless, driven by Playwright (the system
browser, no download; WebGL through SwiftShader, chromium's software renderer).

One served instrument in a scene with a textured wall; the page comes from the view's own server
on 127.0.0.1 (OS-picked ports), the browser camera is set to a known pose, and the screenshot's
pixels are checked where numpy's pinhole projection of that pose puts the wall's quadrants (their
texture colours) and the telescope (its material's green, which moves when a GeoCOM client turns
the instrument). The camera panel's image is fetched from the page and compared with the image
the server rendered. Every request of the page outside loopback is refused and counted.
"""

import io
import math
import os
import shutil
import socket
import time
import urllib.parse

import numpy as np
import pytest

import rtsceres
from rtsceres.files.link_poses import link_poses
from rtsceres.geocom.server import GeoComServer

CHROMIUM = os.environ.get("RTSCERES_CHROMIUM", "/usr/bin/chromium")
if not (os.path.isfile(CHROMIUM) or shutil.which(CHROMIUM)):
    pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium; scripts/setup.sh does)", allow_module_level=True)

# With chromium there, the Python side must be too (pip install .[test] brings playwright and
# viser): a missing one fails, it is not skipped.
import playwright.sync_api as sync_api  # noqa: E402
from PIL import Image  # noqa: E402 (viser's dependency)

from rtsceres.viewer import LiveView  # noqa: E402

#: Chromium's flags for WebGL without a GPU: ANGLE on SwiftShader (headless chromium refuses
#: software WebGL unless told it is wanted).
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
WIDTH, HEIGHT = 1000, 700
#: The browser camera (reference frame, m) and its vertical field of view.
CAMERA_POSITION = np.array([1.3, -1.6, 0.5])
CAMERA_LOOK_AT = np.array([-0.9, 2.0, 0.1])
CAMERA_FOV = math.radians(50.0)
#: Seconds allowed for the page to load, connect and draw, and for one screenshot: SwiftShader
#: draws a frame in ~0.1 s on an idle core, but a shared CI machine may be many times slower.
PAGE_TIMEOUT = 90.0
#: Least chroma (norm of a colour minus its grey level, of 255) of a patch that shows a quadrant:
#: the quadrants have 150 to 190, white and greys 0. The wall is an unlit image plane and shows
#: its texture's colours exactly once drawn (measured), but while the page settles it is seen
#: blended with the white background, so a patch is classified by its hue, not its value.
MIN_CHROMA = 30.0
#: Half size (pixels) of the patches sampled: their median ignores one-pixel lines (beam, frustum,
#: marker rods) and antialiased edges.
PATCH = 3
#: The wall's quadrant colours (RGB); the texture's top-left quadrant is at the quad's origin.
QUADRANTS = {(0, 0): (220, 30, 30), (0, 1): (30, 200, 30), (1, 0): (30, 30, 220), (1, 1): (230, 230, 30)}
WALL_ORIGIN, WALL_U, WALL_V = np.array([-3.0, 4.0, 1.2]), np.array([2.2, 0.0, 0.0]), np.array([0.0, 0.0, -1.6])


def wall_texture():
    tex = np.zeros((64, 64, 3), np.uint8)
    for (row, col), colour in QUADRANTS.items():
        tex[32 * row:32 * row + 32, 32 * col:32 * col + 32] = colour
    return tex


def project(points):
    """Pixel (x right, y down) of reference-frame points seen by the browser camera (pinhole,
    vertical field of view CAMERA_FOV, up +z: viser's camera)."""
    f = CAMERA_LOOK_AT - CAMERA_POSITION
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.atleast_2d(points) - CAMERA_POSITION
    focal = 0.5 * HEIGHT / math.tan(0.5 * CAMERA_FOV)
    z = d @ f
    assert np.all(z > 0), "a checked point is behind the camera"
    return np.column_stack([0.5 * WIDTH + focal * (d @ r) / z, 0.5 * HEIGHT - focal * (d @ u) / z])


def patch(image, xy):
    x, y = (int(round(v)) for v in xy)
    assert PATCH <= x < WIDTH - PATCH and PATCH <= y < HEIGHT - PATCH, f"pixel {xy} is off the screen"
    return np.median(image[y - PATCH:y + PATCH + 1, x - PATCH:x + PATCH + 1, :3].reshape(-1, 3), axis=0)


class Client:
    """A raw GeoCOM client: one request line out, one reply line back."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self.file = self.sock.makefile("rwb")

    def __call__(self, request: str) -> str:
        self.file.write(request.encode() + b"\r\n")
        self.file.flush()
        return self.file.readline().decode().strip()

    def close(self):
        self.file.close()
        self.sock.close()


@pytest.fixture(scope="module")
def served():
    scene = rtsceres.Scene()
    scene.add_quad("wall", WALL_ORIGIN, WALL_U, WALL_V, texture=wall_texture())
    scene.add_prism("p1", (0.8, 3.5, 0.2), 0.06)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    with GeoComServer(rts, port=0) as server:
        view = LiveView.for_server(server, port=0)
        cam = view.server.initial_camera
        cam.position, cam.look_at, cam.up, cam.fov = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0), CAMERA_FOV
        client = Client(server.port)
        try:
            yield server, view, client
        finally:
            client.close()
            view.close()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser, served):
    _, view, _ = served
    outside = []
    context = browser.new_context(viewport={"width": WIDTH, "height": HEIGHT})
    pg = context.new_page()

    def guard(route):
        host = urllib.parse.urlsplit(route.request.url).hostname
        if route.request.url.startswith(("blob:", "data:")) or host in ("127.0.0.1", "localhost"):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    pg.route("**/*", guard)
    pg.goto(view.url, timeout=PAGE_TIMEOUT * 1000)
    pg.outside = outside
    try:
        yield pg
    finally:
        context.close()


def screenshot(pg):
    return np.asarray(Image.open(io.BytesIO(pg.screenshot(timeout=PAGE_TIMEOUT * 1000))).convert("RGB")).astype(float)


def wait_for(condition, what, timeout=PAGE_TIMEOUT):
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value is not None and value is not False:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.25)


def quadrant_centres():
    return {(row, col): WALL_ORIGIN + (col + 0.5) / 2 * WALL_U + (row + 0.5) / 2 * WALL_V for row, col in QUADRANTS}


def wall_drawn(pg):
    img = screenshot(pg)
    centres = quadrant_centres()
    pixels = project(np.array(list(centres.values())))
    ok = all(quadrant_of(patch(img, xy)) == key for key, xy in zip(centres, pixels))
    return img if ok else None


def chroma(colour):
    c = np.asarray(colour, dtype=float)
    return c - c.mean()


def quadrant_of(colour):
    """The wall quadrant whose texture colour has the hue of `colour`, None for a grey."""
    c = chroma(colour)
    if np.linalg.norm(c) < MIN_CHROMA:
        return None
    return min(QUADRANTS, key=lambda k: np.linalg.norm(c / np.linalg.norm(c) - chroma(QUADRANTS[k]) /
                                                        np.linalg.norm(chroma(QUADRANTS[k]))))


def telescope_point(view, phi, theta):
    """The centre of the telescope tube's objective end (reference frame)."""
    poses = link_poses(view.body.origins, phi, theta)
    tube = next(p for p in view.body.bodies["telescope"].parts if p.name == "tube")
    radius, length = tube.size
    return (poses["telescope"] @ tube.pose @ np.array([0.0, 0.0, 0.5 * length, 1.0]))[:3]


def pointings(view):
    """Two pointings of the telescope: at the browser camera (its objective faces the camera),
    and turned by one radian about the standing axis from there."""
    aimed = view.model.aim(CAMERA_POSITION, tool=view.edm)
    phi, theta = float(aimed.phi), float(aimed.theta)
    return (phi, theta), ((phi - 1.0) % (2 * math.pi), theta)


def is_telescope_green(colour):
    """The tube's green (0.15, 0.35, 0.20), lit from any side: green above red by more than 15
    and not below blue (measured: tube (30, 77, 56) and (43, 84, 81)); the housing's grey
    (182, 181, 184), the white background and the camera frustum's blue are not."""
    r, g, b = colour
    return g > r + 15 and g >= b - 5


def point_to(client, phi, theta):
    assert client(f"%R1Q,9027:{phi!r},{theta!r},0,0,0").endswith(":0")


def test_the_page_loads_from_the_view_on_loopback_without_other_network(page, served):
    _, view, _ = served
    assert urllib.parse.urlsplit(view.url).hostname == "127.0.0.1"
    wait_for(lambda: page.get_by_text("plt300").count() > 0 or None, "the panel's title")
    wait_for(lambda: wall_drawn(page) is not None, "the wall")
    assert page.outside == [], f"the page asked for outside addresses: {page.outside}"


def test_the_wall_shows_its_texture_where_the_camera_pose_puts_it(page):
    img = wait_for(lambda: wall_drawn(page), "the wall's quadrants")
    # A point beside the wall is background, not wall colour: the check sees where the wall ends.
    beside = project(WALL_ORIGIN - 0.15 * WALL_U + 0.5 * WALL_V)[0]
    assert quadrant_of(patch(img, beside)) is None
    # Each quadrant's centre shows its own colour and none other's: the texture is not flipped.
    centres = quadrant_centres()
    assert [quadrant_of(patch(img, xy)) for xy in project(np.array(list(centres.values())))] == list(centres)


def test_a_geocom_turn_moves_the_telescope_in_the_next_frames(page, served):
    server, view, client = served
    first, second = pointings(view)
    point_to(client, *first)
    wait_for(lambda: wall_drawn(page) is not None, "the wall")
    p1, p2 = project(np.array([telescope_point(view, *first), telescope_point(view, *second)]))
    assert np.linalg.norm(p1 - p2) > 4 * PATCH, "the two pointings must put the checked point apart on screen"
    wait_for(lambda: is_telescope_green(patch(screenshot(page), p1)) or None, "the telescope at the first pointing")
    assert not is_telescope_green(patch(screenshot(page), p2))
    point_to(client, *second)
    t0 = time.monotonic()
    wait_for(lambda: is_telescope_green(patch(screenshot(page), p2)) or None, "the telescope at the second pointing")
    assert not is_telescope_green(patch(screenshot(page), p1))
    assert time.monotonic() - t0 < PAGE_TIMEOUT


#: View frames a quiet page must see without a websocket message (about a second at 30 a second).
QUIET_FRAMES = 30


def test_the_page_gets_no_message_while_nothing_changes_and_the_turn_when_it_turns(browser, served):
    server, view, client = served
    context = browser.new_context(viewport={"width": WIDTH, "height": HEIGHT})
    pg = context.new_page()
    received = []
    pg.on("websocket", lambda ws: ws.on("framereceived", lambda payload: received.append(len(payload))))
    try:
        pg.goto(view.url, timeout=PAGE_TIMEOUT * 1000)
        pg.wait_for_selector("canvas", timeout=PAGE_TIMEOUT * 1000)

        def quiet():
            """Whether QUIET_FRAMES view frames pass without a message to the page."""
            n, frames = len(received), view.frames
            deadline = time.monotonic() + PAGE_TIMEOUT
            while view.frames < frames + QUIET_FRAMES and time.monotonic() < deadline:
                pg.wait_for_timeout(50)   # playwright delivers the page's events while it waits
            return view.frames >= frames + QUIET_FRAMES and len(received) == n
        # Once the scene has arrived, an instrument at rest sends nothing, frame after frame.
        wait_for(quiet, "a stretch of view frames without a message to the page")
        assert received, "the page got the scene over its websocket"
        n = len(received)
        point_to(client, (server.instrument.phi + 0.5) % (2 * math.pi), server.instrument.theta)
        # (playwright hands over the page's events only while it waits itself)
        wait_for(lambda: pg.wait_for_timeout(100) or len(received) > n, "the turn and the panel sent to the page")
        wait_for(quiet, "the page quiet again with the instrument at rest")
    finally:
        context.close()


def test_the_camera_panel_shows_the_image_the_server_rendered(page, served):
    server, view, client = served
    aimed = view.model.aim(WALL_ORIGIN + 0.3 * WALL_U + 0.6 * WALL_V, tool=view.cam)
    phi, theta = aimed.phi, aimed.theta
    point_to(client, float(phi), float(theta))   # the camera looks at the wall's edge
    assert client("%R1Q,23623:0").endswith(":0")   # CAM_TakeImage
    newest = server.instrument.images.files()[-1].name
    expected = np.asarray(Image.open(io.BytesIO(server.instrument.images.read(newest))).convert("RGB"))
    camera = view.model.cameras[view.cam]
    assert expected.shape == (camera.height, camera.width, 3) and expected.std() > 0  # not a blank image

    def shown():
        data = page.evaluate("""async ([w, h]) => {
            for (const img of document.querySelectorAll('img')) {
                if (img.naturalWidth === w && img.naturalHeight === h) {
                    const r = await fetch(img.src);
                    return Array.from(new Uint8Array(await r.arrayBuffer()));
                }
            }
            return null; }""", [int(camera.width), int(camera.height)])
        return None if data is None else np.asarray(Image.open(io.BytesIO(bytes(data))).convert("RGB"))

    image = wait_for(shown, "the camera image in the panel")
    np.testing.assert_array_equal(image, expected)


def docs_screenshot(path):
    """The screenshot of docs/live-view.md, from this file's set-up: the instrument measuring the
    wall reflectorless, a camera image taken, a moving prism on its trajectory."""
    scene = rtsceres.Scene()
    scene.add_quad("wall", WALL_ORIGIN, WALL_U, WALL_V, texture=wall_texture())
    scene.add_prism("p1", (0.8, 3.5, 0.2), 0.06)
    scene.add_prism("walker", lambda t: (0.6 + 0.5 * math.cos(0.3 * t), 2.5 + 0.5 * math.sin(0.3 * t), -0.1), 0.06)
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300", scene=scene), port=0) as server, \
            LiveView.for_server(server, port=0) as view:
        cam = view.server.initial_camera
        cam.position, cam.look_at, cam.up, cam.fov = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0), CAMERA_FOV
        client = Client(server.port)
        aimed = view.model.aim(WALL_ORIGIN + 0.45 * WALL_U + 0.55 * WALL_V)
        for line in ("%R1Q,17021:1", f"%R1Q,9027:{aimed.phi!r},{aimed.theta!r},0,0,0", "%R1Q,2008:1,1",
                     "%R1Q,2108:0,1", "%R1Q,23623:0"):
            client(line)
        with sync_api.sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            pg = b.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            pg.goto(view.url, timeout=PAGE_TIMEOUT * 1000)
            wait_for(lambda: wall_drawn(pg), "the wall")
            for button in pg.locator(".mantine-Notification-closeButton, button[aria-label='Close']").all():
                button.click()   # the "software WebGL" notice of a browser without GPU
            time.sleep(3.0)
            Image.fromarray(screenshot(pg).astype(np.uint8)).quantize(64).save(path, optimize=True)
            b.close()
        client.close()


if __name__ == "__main__":
    import sys

    docs_screenshot(sys.argv[1] if len(sys.argv) > 1 else "docs/images/live-view.png")
