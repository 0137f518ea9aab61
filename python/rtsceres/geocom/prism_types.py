"""The prism types of ``BAP_SetPrismType`` and the prism constant each sets.

The types are GeoCOM's BAP_PRISMTYPE (TPS1100: 0-6, TPS1200 on: 7-12; the names of geocompy's
``geocompy.geo.gcdata.Prism``); the constants are Leica's, in Leica's convention (relative to the
circular prism, whose absolute constant is -34.4 mm: `rtsceres.scene.prisms`), as the reference
manual's prism types and Leica's reflector tables list them: circular GPR1 / GPR121 0.0 mm, mini
GMP101 +17.5 mm, reflector tape +34.4 mm, 360 degree GRZ4 / GRZ122 +23.1 mm, mini 360 degree
GRZ101 +30.0 mm, mini zero GMP111-0 0.0 mm, HDS target +34.4 mm, GRZ121 +23.1 mm, MPR122
+28.1 mm. The user types (USER1-3, USER) have no constant of their own: selecting one keeps the
constant set last (``TMC_SetPrismCorr``), as the instrument keeps the user's definition.
"""

from __future__ import annotations

from typing import Dict, Optional

__all__ = ["PRISM_CONSTANTS", "PRISM_TYPES", "constant_of"]

#: {BAP_PRISMTYPE: prism constant (m, Leica's convention) or None for a user type}.
PRISM_CONSTANTS: Dict[int, Optional[float]] = {
    0: 0.0,        # BAP_PRISM_ROUND: Leica circular prism
    1: 0.0175,     # BAP_PRISM_MINI: Leica mini prism
    2: 0.0344,     # BAP_PRISM_TAPE: Leica reflector tape
    3: 0.0231,     # BAP_PRISM_360: Leica 360 degree prism
    4: None,       # BAP_PRISM_USER1
    5: None,       # BAP_PRISM_USER2
    6: None,       # BAP_PRISM_USER3
    7: 0.0300,     # BAP_PRISM_360_MINI: Leica mini 360 degree prism
    8: 0.0,        # BAP_PRISM_MINI_ZERO: Leica mini zero prism
    9: None,       # BAP_PRISM_USER: user defined
    10: 0.0344,    # BAP_PRISM_NDS_TAPE: Leica HDS target
    11: 0.0231,    # BAP_PRISM_GRZ121_ROUND: Leica GRZ121 360 degree prism
    12: 0.0281,    # BAP_PRISM_MA_MPR122: Leica MPR122 360 degree prism
}
PRISM_TYPES = tuple(PRISM_CONSTANTS)


def constant_of(prism_type: int, current: float) -> float:
    """The prism constant (m) after selecting `prism_type`: its Leica constant, or `current` for
    a user type. KeyError for a type that is none."""
    constant = PRISM_CONSTANTS[prism_type]
    return current if constant is None else constant
