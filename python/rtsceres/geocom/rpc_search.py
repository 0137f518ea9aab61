"""The search programs of the served instrument: PowerSearch, the search window, the user spiral
and the fine-adjust mode (AUT and BAP; only a motorised instrument has them, and only with ATR:
without, every request answers NA).

Numbers, parameters and codes are the GeoCOM reference's (TPS1200 and TS/MS instruments), as
geocompy 1.0.0 sends them (``geocompy.geo.aut``):

===== ========================= ========================================= ===========================
RPC   procedure                 parameters                                reply
===== ========================= ========================================= ===========================
9043  AUT_SetSearchArea         Hz centre, V centre, Hz range, V range,
                                enabled
9042  AUT_GetSearchArea                                                   the same five
9047  AUT_PS_SetRange           closest, farthest (m, integers)
9048  AUT_PS_EnableRange        enabled
9052  AUT_PS_SearchWindow                                                 AUT_NO_WORKING_AREA 8720
                                                                          without an enabled window
9051  AUT_PS_SearchNext         direction (1 clockwise, -1 anticlockwise),
                                swing
9041  AUT_SetUserSpiral         Hz range, V range
9040  AUT_GetUserSpiral                                                   Hz range, V range
17020 BAP_SearchTarget          (bDummy)
9031  AUT_SetFineAdjustMode     mode (AUT_ADJMODE 0 angle, 1 point, 2 defined tolerance)
9030  AUT_GetFineAdjustMode                                               mode
===== ========================= ========================================= ===========================

What they find are the scene's prisms the ATR sees (`rtsceres.geocom.atr.seen_prisms`: in range,
the aperture facing the instrument, nothing in front; aimed with the model's own ``aim`` in the
current face), and a search that finds one ends with the ATR on it (`rpc_positioning.aim_at`):

* ``AUT_PS_SearchNext(direction, swing)``: PowerSearch turns the instrument a full turn about
  its standing axis in `direction`, its fan reaching `POWERSEARCH_HALF_FAN` above and below the
  current line of sight, and stops at the first prism the fan meets. The sweep starts just past
  the ATR's field (`ATR_HALF_FIELD`: the prism in view now is the last one found, after the full
  turn) or, with `swing`, `SWING` against the direction (10 gon, geocompy's docstring: a prism just
  behind the line of sight is found first).
* ``AUT_PS_SearchWindow``: PowerSearch within the search window (``AUT_SetSearchArea``: its
  centre as circle readings Hz, V, its full Hz and V ranges; enabled by its flag), the prism
  nearest the window's centre. No enabled window of some extent: AUT_NO_WORKING_AREA.
* Both honour the range limits (``AUT_PS_SetRange``: closest 0 .., farthest closest + 10 ..
  `POWERSEARCH_MAX_RANGE` m, geocompy's bounds) once ``AUT_PS_EnableRange(1)``; disabled, the
  range is 0 .. `POWERSEARCH_MAX_RANGE` m.
* ``BAP_SearchTarget``: a search in the user spiral's window (``AUT_SetUserSpiral``: full Hz and
  V ranges, around the line of sight), as ``AUT_Search`` with that window.

No prism found: AUT_NO_TARGET (8710), the motors stay. The fine-adjust mode is kept and read
back: the simulated ATR ends on the prism in every mode. Out-of-range values: IVPARAM.
"""

from __future__ import annotations

import math

from rtsceres.geocom.angles import TWO_PI, wrap, wrap_pm
from rtsceres.geocom.atr import ATR_HALF_FIELD, seen_prisms
from rtsceres.geocom.codes import Reply
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.rpc_positioning import aim_at, check_search_window, search_window
from rtsceres.geocom.wire import ParamError

__all__ = ["rpcs", "POWERSEARCH_HALF_FAN", "POWERSEARCH_MAX_RANGE", "SWING", "MIN_RANGE_SPAN",
           "DEFAULT_USER_SPIRAL", "FINE_ADJUST_MODES", "DIRECTIONS"]

#: Half the vertical extent of the PowerSearch fan (rad): 20 degrees above and below the line of
#: sight, the order of the fan current instruments' data sheets give (about 40 degrees).
POWERSEARCH_HALF_FAN = math.radians(20.0)
#: Farthest PowerSearch range (m): the upper bound of AUT_PS_SetRange and the range with the
#: limits disabled ("[0; 400]" in geocompy's AUT_PS_EnableRange docstring).
POWERSEARCH_MAX_RANGE = 400
#: The least farthest - closest of AUT_PS_SetRange (m): geocompy's "[closest + 10; 400]".
MIN_RANGE_SPAN = 10
#: How far against its direction PowerSearch with `swing` starts (rad): 10 gon.
SWING = math.pi / 20.0
#: The user spiral's window until a client sets one (full Hz, V ranges, rad): what BAP_SearchTarget
#: searched before the spiral was served.
DEFAULT_USER_SPIRAL = (0.2, 0.2)
#: AUT_ADJMODE: 0 AUT_NORM_MODE (angle tolerance), 1 AUT_POINT_MODE (point tolerance),
#: 2 AUT_DEFINE_MODE (the tolerance of AUT_SetTol).
FINE_ADJUST_MODES = (0, 1, 2)
#: AUT_PS_SearchNext's directions: 1 clockwise (Hz increasing), -1 anticlockwise.
DIRECTIONS = (1, -1)


def _range_of(state) -> tuple:
    return state["range"] if state["range_on"] else (0, POWERSEARCH_MAX_RANGE)


def _in_range(state, distance: float) -> bool:
    lo, hi = _range_of(state)
    return lo <= distance <= hi


def search_next(s, state, direction: int, swing: bool) -> None:
    """PowerSearch for the next prism in `direction` (module docstring); AUT_NO_TARGET if none."""
    start = -SWING if swing else ATR_HALF_FIELD
    best = None
    for phi, theta, name, d in seen_prisms(s, _range_of(state)[1]):
        if not _in_range(state, d) or abs(theta - s.theta) > POWERSEARCH_HALF_FAN:
            continue
        turn = (direction * wrap_pm(phi - s.phi) - start) % TWO_PI  # how far the sweep turns to it
        if best is None or (turn, d) < best[0]:
            best = ((turn, d), phi, theta, name)
    if best is None:
        raise Reply(RC.AUT_NO_TARGET)
    aim_at(s, *best[1:])


def search_in_window(s, state) -> None:
    """PowerSearch in the search window (module docstring): the prism nearest its centre."""
    hz, v, width, height, enabled = state["area"]
    if not enabled or width <= 0.0 or height <= 0.0:
        raise Reply(RC.AUT_NO_WORKING_AREA)
    centre_phi, centre_theta = wrap(hz - s.orientation), v
    best = None
    for phi, theta, name, d in seen_prisms(s, _range_of(state)[1]):
        dh, dv = wrap_pm(phi - centre_phi), theta - centre_theta
        if not _in_range(state, d) or abs(dh) > 0.5 * width or abs(dv) > 0.5 * height:
            continue
        score = math.hypot(dh, dv)
        if best is None or score < best[0]:
            best = (score, phi, theta, name)
    if best is None:
        raise Reply(RC.AUT_NO_TARGET)
    aim_at(s, *best[1:])


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler[, defaults])} of the search programs on
    the `ServedInstrument` s; none without motors."""
    if not s.motorized:
        return {}
    state = {
        "area": (0.0, 0.5 * math.pi, 0.0, 0.0, False),  # no window until a client sets one
        "range": (0, POWERSEARCH_MAX_RANGE),
        "range_on": False,
        "spiral": DEFAULT_USER_SPIRAL,
        "adjust": 0,
    }

    def with_atr(handler):
        def run(*values):
            if not s.atr:
                raise Reply(RC.NA)
            return handler(*values)
        return run

    def set_area(hz, v, width, height, enabled):
        check_search_window(width, height)
        state["area"] = (wrap(hz), v, width, height, bool(enabled))
        return ()

    def set_range(closest, farthest):
        if not (0 <= closest and closest + MIN_RANGE_SPAN <= farthest <= POWERSEARCH_MAX_RANGE):
            raise ParamError(f"PowerSearch range: closest >= 0, farthest closest + {MIN_RANGE_SPAN} .. "
                             f"{POWERSEARCH_MAX_RANGE} m")
        state["range"] = (closest, farthest)
        return ()

    def enable_range(on):
        state["range_on"] = bool(on)
        return ()

    def next_prism(direction, swing):
        if direction not in DIRECTIONS:
            raise ParamError("direction 1 (clockwise) or -1 (anticlockwise)")
        search_next(s, state, direction, bool(swing))
        return ()

    def window():
        search_in_window(s, state)
        return ()

    def set_spiral(width, height):
        check_search_window(width, height)
        state["spiral"] = (width, height)
        return ()

    def search_target(dummy):
        search_window(s, *state["spiral"])
        return ()

    def set_adjust(mode):
        if mode not in FINE_ADJUST_MODES:
            raise ParamError(f"fine-adjust mode: one of {list(FINE_ADJUST_MODES)} (AUT_ADJMODE)")
        state["adjust"] = mode
        return ()

    table = {
        9043: ("AUT_SetSearchArea", "ffffb", set_area, (True,)),
        9042: ("AUT_GetSearchArea", "", lambda: state["area"]),
        9047: ("AUT_PS_SetRange", "ii", set_range),
        9048: ("AUT_PS_EnableRange", "b", enable_range),
        9052: ("AUT_PS_SearchWindow", "", window),
        9051: ("AUT_PS_SearchNext", "ib", next_prism, (False,)),
        9041: ("AUT_SetUserSpiral", "ff", set_spiral),
        9040: ("AUT_GetUserSpiral", "", lambda: state["spiral"]),
        17020: ("BAP_SearchTarget", "i", search_target),
        9031: ("AUT_SetFineAdjustMode", "i", set_adjust),
        9030: ("AUT_GetFineAdjustMode", "", lambda: (state["adjust"],)),
    }
    return {rpc: (entry[0], entry[1], with_atr(entry[2])) + tuple(entry[3:]) for rpc, entry in table.items()}
