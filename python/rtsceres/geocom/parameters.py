"""How the served instrument reads a request's parameters beyond their types: the defaults of
trailing parameters a client may leave out, and the bounds every double must keep.

Defaults (`DEFAULTS`): the reserved ``bDummy`` flags (the manual: "always FALSE") and the modes the
manual names as the default (AUT_NORMAL positioning without ATR, MOT_NORMAL stop, TMC_AUTO_INC
inclination, BAP_DEF_DIST program). Client programs send these requests without them: ulyxes'
``ChangeFaceMsg`` is ``%R1Q,9028:`` and its ``SearchTargetMsg`` ``%R1Q,17020:`` (zsiki/ulyxes,
pyapi/leicameasureunit.py), and a TPS1200 answers them. A procedure's own table entry may carry its
defaults as a fourth element instead.

Bounds (`check`): every double is finite and within `MAX_DOUBLE`; the angles of the procedures in
`ANGLE_PARAMETERS` within `MAX_ANGLE`. A request beyond them answers IVPARAM before its procedure
runs, so no procedure wraps, multiplies or integrates 1e308.
"""

from __future__ import annotations

import math
from typing import Dict, Sequence, Tuple

from rtsceres.geocom.wire import ParamError

__all__ = ["DEFAULTS", "ANGLE_PARAMETERS", "MAX_ANGLE", "MAX_DOUBLE", "check", "defaults_of"]

#: {RPC: values of its last parameters when a request leaves them out}.
DEFAULTS: Dict[int, Tuple] = {
    9027: (0, 0, 0),  # AUT_MakePositioning(Hz, V[, AUT_NORMAL, AUT_POSITION, bDummy])
    9028: (0, 0, 0),  # AUT_ChangeFace([AUT_NORMAL, AUT_POSITION, bDummy])
    9029: (0,),  # AUT_Search(Hz area, V area[, bDummy])
    9037: (0,),  # AUT_FineAdjust(Hz area, V area[, bDummy])
    17020: (0,),  # BAP_SearchTarget([bDummy])
    17017: (2,),  # BAP_MeasDistanceAngle([BAP_DEF_DIST])
    6002: (0,),  # MOT_StopController([MOT_NORMAL])
    2008: (1,),  # TMC_DoMeasure(command[, TMC_AUTO_INC])
}

#: Largest |double| any parameter may have: beyond every GeoCOM quantity (coordinates in metres,
#: distances, times in ms, pressures) by orders of magnitude, far below where float arithmetic
#: on it loses the metre.
MAX_DOUBLE = 1e12
#: Largest |angle| (rad) of a direction parameter: two full turns either way covers every circle
#: reading convention (0 .. 2 pi, -pi .. pi, face II's V up to 2 pi) and keeps the reduction to the
#: circle exact to 1e-15 rad.
MAX_ANGLE = 4.0 * math.pi
#: {RPC: indices of its parameters that are angles (rad)}.
ANGLE_PARAMETERS: Dict[int, Tuple[int, ...]] = {
    9027: (0, 1),  # AUT_MakePositioning Hz, V
    9029: (0, 1),  # AUT_Search Hz, V area
    9037: (0, 1),  # AUT_FineAdjust Hz, V area
    2113: (0,),  # TMC_SetOrientation Hz
    9007: (0, 1),  # AUT_SetTol
    9043: (0, 1, 2, 3),  # AUT_SetSearchArea centre Hz, V, ranges
    9041: (0, 1),  # AUT_SetUserSpiral ranges
}


def defaults_of(rpc: int, entry: Sequence) -> Tuple:
    """The defaults of the trailing parameters of table `entry` (name, signature, handler
    [, defaults]) of procedure `rpc`."""
    return tuple(entry[3]) if len(entry) > 3 else DEFAULTS.get(rpc, ())


def check(rpc: int, values: list) -> list:
    """`values` if every double is within the bounds (module docstring), else ParamError."""
    for value in values:
        if isinstance(value, float) and not abs(value) <= MAX_DOUBLE:
            raise ParamError(f"{value!r} is beyond {MAX_DOUBLE:g}")
    for k in ANGLE_PARAMETERS.get(rpc, ()):
        if k < len(values) and isinstance(values[k], float) and not abs(values[k]) <= MAX_ANGLE:
            raise ParamError(f"angle {values[k]!r} rad is beyond {MAX_ANGLE:.6f} (two turns)")
    return values
