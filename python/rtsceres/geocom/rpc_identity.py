"""COM and CSV procedures of the served instrument: the handshake, reply precision and identity.

``COM_SetDoublePrecision`` sets the decimals of the reals in every later reply (0 .. 15, default
15). ``CSV_GetInstrumentName`` is "rtsceres <simulator name>" (at most `MAX_NAME` characters),
``CSV_GetDeviceConfig`` a TS1x-class total station whose capability flags say what the served
instrument has: laser pointer and reflectorless EDM always, motors and ATR as it was served.
``CSV_GetDateTime`` is the machine's UTC time.
"""

from __future__ import annotations

import datetime

from rtsceres.geocom.wire import Byte

__all__ = ["rpcs", "MAX_NAME"]

#: Longest instrument name sent.
MAX_NAME = 64
_DEVICE_CLASS = 600  # a TS1x-class total station (geocompy DeviceClass.CLASS_TS1X_1)
_CAP_MOTORIZED, _CAP_ATR, _CAP_POINTER, _CAP_REFLECTORLESS = 0x4, 0x8, 0x200, 0x400


def capabilities(s) -> int:
    """CSV_GetDeviceConfig's capability flags of the served instrument `s`."""
    flags = _CAP_POINTER | _CAP_REFLECTORLESS
    if s.motorized:
        flags |= _CAP_MOTORIZED
    if s.atr:
        flags |= _CAP_ATR
    return flags


def _datetime_now():
    t = datetime.datetime.now(datetime.timezone.utc)
    return t.year, Byte(t.month), Byte(t.day), Byte(t.hour), Byte(t.minute), Byte(t.second)


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler)} of the COM and CSV procedures on the
    `ServedInstrument` s."""
    return {
        0: ("COM_NullProc", "", lambda: ()),
        107: ("COM_SetDoublePrecision", "i",
              s.setter("precision", lambda digits: 0 <= digits <= 15, "double precision is 0 .. 15 digits")),
        108: ("COM_GetDoublePrecision", "", lambda: (s.precision,)),
        110: ("COM_GetSWVersion", "", lambda: (3, 50, 0)),
        5003: ("CSV_GetInstrumentNo", "", lambda: (1,)),
        5004: ("CSV_GetInstrumentName", "", lambda: (f"rtsceres {s.name}"[:MAX_NAME],)),
        5008: ("CSV_GetDateTime", "", _datetime_now),
        5011: ("CSV_GetIntTemp", "", lambda: (20,)),
        5034: ("CSV_GetSWVersion", "", lambda: (1, 0, 0)),
        5035: ("CSV_GetDeviceConfig", "", lambda: (_DEVICE_CLASS, capabilities(s))),
    }
