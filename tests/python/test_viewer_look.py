"""The page's looks (`LiveView(look=...)`): the plain default draws no shadows (the default lights
switched to cast none, every scene node neither casting nor receiving), the shaded look is viser's
own (no light message, every node casting and receiving), both show the same nodes; a look that
is not one of `LOOKS` is refused with a clear error. Read from what viser keeps to send every page
that connects (its message buffer), not from a browser."""

import math

import numpy as np
import pytest

import rtsceres

pytest.importorskip("viser", reason="the live view needs viser (pip install .[view])")
from viser import _messages  # noqa: E402

from rtsceres.viewer import LiveView  # noqa: E402
from rtsceres.viewer.live_view import DEFAULT_LOOK, LOOKS  # noqa: E402

#: A rate that never fires during a test: the views send only what they build.
MANUAL = 0.01


def scene():
    """Every kind of node the view draws: a textured quad (an image plane), a textured mesh that is
    not a rectangle (glTF), an untextured surface, a fixed and a moving prism, a point target."""
    s = rtsceres.Scene()
    texture = np.zeros((8, 8, 3), np.uint8)
    texture[:4] = (200, 30, 30)
    s.add_quad("wall", (-1.0, 4.0, 1.0), (2.0, 0.0, 0.0), (0.0, 0.0, -1.5), texture=texture)
    s.add_quad("slanted", (-1.0, 6.0, 1.0), (2.0, 0.5, 0.0), (0.3, 0.0, -1.5), texture=texture)
    s.add_quad("plain", (2.0, 4.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0))
    s.add_prism("p1", (0.8, 3.5, 0.2), 0.06)
    s.add_prism("walker", lambda t: (0.5 * math.cos(t), 3.0, 0.0), 0.06)
    s.add("T1", (0.0, 8.0, 0.5))
    return s


def kept(view):
    """The messages viser keeps for a page that connects now, oldest first."""
    buffer = view.server._websock_server.get_message_buffer()
    return [buffer.message_from_id[k] for k in sorted(buffer.message_from_id)]


def shadow_props(view):
    """{node name: (cast_shadow, receive_shadow)} of every node the view created with such props."""
    out = {}
    for message in kept(view):
        props = getattr(message, "props", None)
        if isinstance(message, _messages._CreateSceneNodeMessage) and hasattr(props, "cast_shadow"):
            out[message.name] = (props.cast_shadow, props.receive_shadow)
    return out


def lights(view):
    return [m for m in kept(view) if isinstance(m, _messages.EnableLightsMessage)]


def test_the_plain_look_draws_no_shadows_and_the_shaded_look_is_visers():
    assert DEFAULT_LOOK == "plain" and set(LOOKS) == {"plain", "shaded"}
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene())
    with LiveView(rts, port=0, rate=MANUAL) as plain, LiveView(rts, port=0, rate=MANUAL, look="shaded") as shaded:
        assert plain.look == "plain" and shaded.look == "shaded"
        flat, lit = shadow_props(plain), shadow_props(shaded)
        # The same nodes in both looks: the body's parts, the frustum, the point, every scene item.
        assert set(flat) == set(lit)
        parts = sum(len(body.parts) for body in plain.body.bodies.values())
        assert sum(name.startswith("/instrument/") for name in flat) == parts + 1   # + the frustum
        for item in ("surfaces/wall", "surfaces/slanted", "surfaces/plain", "prisms/p1", "prisms/walker",
                     "targets/T1"):
            assert f"/scene/{item}" in flat, item
        assert "/measured_point" in flat
        assert all(v == (False, False) for v in flat.values()), {k: v for k, v in flat.items() if v != (False, False)}
        assert all(v == (True, True) for v in lit.values()), {k: v for k, v in lit.items() if v != (True, True)}
        # The plain look switches the default lights' shadows off, and keeps the lights on.
        assert [(m.enabled, m.cast_shadow) for m in lights(plain)] == [(True, False)]
        assert lights(shaded) == []   # viser's defaults: lights on, casting shadows


@pytest.mark.parametrize("look", ["fancy", "Plain", "", None, 1, True])
def test_a_look_that_is_not_one_of_the_looks_is_refused_with_a_clear_error(look):
    rts = rtsceres.VirtualRTS.preset("plt300")
    with pytest.raises(ValueError, match=r"look must be one of 'plain', 'shaded', got"):
        LiveView(rts, port=0, rate=MANUAL, look=look)
