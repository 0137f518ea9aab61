"""GeoCOM return codes the served instrument uses (names and numbers of Leica's GeoCOM reference
manuals; geocompy's ``GeoComCode`` has the full list).

A reply carries two codes: RC_COM, the communication layer's (0 ok; the request could not be
decoded, the procedure is unknown, the checksum is wrong) and RC, the procedure's own result.
Values are valid when RC is OK, and for the warnings that say so (TMC_ANGLE_OK: angles valid, no
distance). A handler answers a non-OK RC by raising `Reply`.
"""

from __future__ import annotations

import enum

__all__ = ["ReturnCode", "Reply"]


class ReturnCode(enum.IntEnum):
    OK = 0
    UNDEFINED = 1  # unknown error, result unspecified: a procedure failed in a way it does not name
    IVPARAM = 2  # a parameter out of range or of the wrong type / count
    NOT_IMPL = 5
    TIME_OUT = 6  # the work did not finish within its time budget
    SYSBUSY = 13  # the system is busy with other long work: try again later
    NA = 27  # not available on this instrument (no camera, no motor, ...)
    MOT_BUSY = 1793  # the motor controller is already started
    MOT_NOT_OCONST = 1794  # velocities need the constant-speed controller mode
    MOT_NOT_CONFIG = 1795  # the motor controller was not started
    MOT_NOT_BUSY = 1798  # no motor controller to stop
    TMC_ANGLE_OK = 1285  # angles valid, no distance
    TMC_DIST_ERROR = 1292  # no distance: nothing reflected the beam, or no distance measured
    COM_CANT_DECODE_REQ = 3080  # RC_COM: the request line is not GeoCOM
    COM_PROC_UNAVAIL = 3081  # RC_COM: this instrument has no such procedure
    COM_SRVR_RX_CHECKSUM_ERROR = 3101  # RC_COM: the request's CRC does not match
    AUT_NO_TARGET = 8710  # ATR / search found no prism
    AUT_NO_WORKING_AREA = 8720  # PowerSearch in a window: no window defined (enabled)
    CAM_NOT_READY = 13824


class Reply(Exception):
    """Raised by an RPC handler to answer a non-OK return code (values optional)."""

    def __init__(self, rc: int, values=()):
        self.rc, self.values = int(rc), tuple(values)
