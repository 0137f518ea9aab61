"""The GeoCOM ASCII wire format: request parsing, reply formatting, CRC-16/ARC.

Request::

    [<LF>]%R1Q,<RPC>[,<TrId>[,<CRC>]]:[<P0>][,<P1>...]<CR><LF>

Reply::

    %R1P,<RC_COM>,<TrId>[,<CRC>]:<RC>[,<P0>,...]<CR><LF>

* TrId: the request's transaction id is echoed; 0 when the request had none.
* CRC: CRC-16/ARC (reflected polynomial 0xA001, initial value 0), in decimal, over the message
  without its ``,<CRC>`` field (and without the line end). A request that carries one is verified
  (a mismatch: RC_COM COM_SRVR_RX_CHECKSUM_ERROR) and answered with one.
* Values: doubles in fixed-point notation rounded to ``precision`` digits after the decimal point
  (``COM_SetDoublePrecision``, default 15: 5e-16 absolute round-off, enough for an exact loop),
  trailing zeros dropped as an instrument sends them (``1013.25``, ``12.0``, never ``-0.0``);
  requests may also use exponent notation. Integers in decimal (requests also ``0x..``), booleans
  1/0, strings in double quotes, bytes as two hex digits in single quotes (``'0C'``), a block of
  bytes (FTR_Download) as a string of hex digits (``"89504E47"``, what geocompy's
  ``ftr.download`` decodes). Strings in
  replies carry the manual's escapes: every character outside printable ASCII, the double quote
  and the backslash as ``\\xHH`` (UTF-8 bytes above U+007F); requests may use ``\\xHH`` or a
  backslash before the character itself.

Parameters are read as an instrument reads them (`parse_params`): parameters beyond the
procedure's own are ignored (real TPS1200, MS50 and MS60 answer such requests with RC 0, and
client programs send them), missing trailing parameters take the defaults the procedure has
(`rtsceres.geocom.parameters`), others are IVPARAM.

A line that is not a request raises `WireError` with the RC_COM and TrId of the error reply; a
parameter of the wrong type or count raises `ParamError` (the procedure answers IVPARAM).
"""

from __future__ import annotations

import math
import re
from typing import List, NamedTuple, Optional, Sequence

from rtsceres.geocom.codes import ReturnCode

__all__ = [
    "Byte",
    "MAX_LINE",
    "ParamError",
    "Request",
    "WireError",
    "crc16_arc",
    "format_double",
    "format_reply",
    "format_string",
    "parse_params",
    "parse_request",
]

#: Longest request line accepted (bytes, without the line end). The longest real request (a
#: string parameter of 255 characters plus a few numbers) is far below; longer lines are answered
#: with COM_CANT_DECODE_REQ and discarded up to the next line end.
MAX_LINE = 1024
#: Longest string parameter (characters): file names and instrument names.
MAX_STRING = 255

_HEADER = re.compile(r"%R1Q,(\d{1,5})(?:,(\d{1,5})(?:,(\d{1,5}))?)?:")
_FLOAT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,3})?")
_INT = re.compile(r"[+-]?\d{1,19}|0[xX][0-9a-fA-F]{1,16}")
_BYTE = re.compile(r"'([0-9a-fA-F]{2})'")
_HEX_ESCAPE = re.compile(r"\\x([0-9a-fA-F]{2})")
# Characters a reply's string carries as themselves: printable ASCII but the quote and backslash.
_PLAIN = frozenset(chr(c) for c in range(0x20, 0x7F)) - {'"', "\\"}


class Byte(int):
    """A GeoCOM byte value, sent as two hex digits in single quotes."""


class WireError(Exception):
    """A line that is not a GeoCOM request: answered with RC_COM = comcode and TrId = trid."""

    def __init__(self, comcode: int, trid: int, message: str):
        super().__init__(message)
        self.comcode, self.trid = int(comcode), int(trid)


class ParamError(ValueError):
    """A parameter of the wrong type, count or range: the procedure answers IVPARAM."""


class Request(NamedTuple):
    rpc: int
    trid: int
    crc: bool  # the request carried a (valid) CRC: answer with one
    params: str  # the raw parameter text after the colon


def _crc_table() -> tuple:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_arc(data: bytes) -> int:
    """CRC-16/ARC: reflected polynomial 0xA001, initial value 0, no final xor (check value of
    b"123456789": 0xBB3D); a byte at a time by table."""
    crc = 0
    table = _CRC_TABLE
    for byte in data:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc


def parse_request(line: bytes) -> Request:
    """Parse one request line (without CR LF; leading LF / CR already stripped)."""
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise WireError(ReturnCode.COM_CANT_DECODE_REQ, 0, "not ASCII") from None
    m = _HEADER.match(text)
    if m is None or not text.isprintable():
        raise WireError(ReturnCode.COM_CANT_DECODE_REQ, 0, f"not a GeoCOM request: {text[:40]!r}")
    rpc, trid, crc = int(m.group(1)), int(m.group(2) or 0), m.group(3)
    if rpc > 65535 or trid > 65535:
        raise WireError(ReturnCode.COM_CANT_DECODE_REQ, 0, "RPC or TrId out of range")
    params = text[m.end():]
    if crc is not None:
        body = f"%R1Q,{m.group(1)}" + (f",{m.group(2)}" if m.group(2) is not None else "") + ":" + params
        if int(crc) != crc16_arc(body.encode("ascii")):
            raise WireError(ReturnCode.COM_SRVR_RX_CHECKSUM_ERROR, trid, "CRC mismatch")
    return Request(rpc, trid, crc is not None, params)


def _split(params: str) -> List[str]:
    """Split at commas outside double-quoted strings (backslash escapes inside them)."""
    if params == "":
        return []
    out, start, quoted, escaped = [], 0, False, False
    for k, ch in enumerate(params):
        if escaped:
            escaped = False
        elif quoted and ch == "\\":
            escaped = True
        elif ch == '"':
            quoted = not quoted
        elif ch == "," and not quoted:
            out.append(params[start:k])
            start = k + 1
    if quoted:
        raise ParamError("unterminated string")
    out.append(params[start:])
    return out


def _parse_value(token: str, kind: str):
    token = token.strip()
    if kind == "f":
        if _FLOAT.fullmatch(token) is None:
            raise ParamError(f"not a number: {token[:30]!r}")
        value = float(token)
        if not math.isfinite(value):
            raise ParamError(f"not a finite number: {token[:30]!r}")
        return value
    if kind in "ib":
        if _INT.fullmatch(token) is None:
            raise ParamError(f"not an integer: {token[:30]!r}")
        value = int(token, 16) if token[:2] in ("0x", "0X") else int(token)
        if kind == "b" and value not in (0, 1):
            raise ParamError(f"not a boolean (0 or 1): {token[:30]!r}")
        return bool(value) if kind == "b" else value
    if kind == "s":
        if len(token) < 2 or token[0] != '"' or token[-1] != '"':
            raise ParamError(f"not a string in double quotes: {token[:30]!r}")
        body, out, k = token[1:-1], bytearray(), 0
        while k < len(body):
            if body[k] == "\\" and k + 1 < len(body):
                m = _HEX_ESCAPE.match(body, k)
                if m is not None:  # the manual's \\xHH: one byte
                    out.append(int(m.group(1), 16))
                    k = m.end()
                    continue
                k += 1
            elif body[k] in '"\\':
                raise ParamError("unescaped quote or backslash in a string")
            out += body[k].encode("ascii")  # the line is ASCII (parse_request)
            k += 1
        try:
            text = out.decode("utf-8")
        except UnicodeDecodeError:
            text = out.decode("latin-1")
        if len(text) > MAX_STRING:
            raise ParamError(f"string longer than {MAX_STRING} characters")
        return text
    if kind == "B":
        m = _BYTE.fullmatch(token)
        if m is None:
            raise ParamError(f"not a byte ('HH'): {token[:30]!r}")
        return Byte(int(m.group(1), 16))
    raise AssertionError(kind)


def parse_params(params: str, signature: str, defaults: Sequence = ()) -> list:
    """The parameter values of a request, one type letter per parameter in `signature`: f double,
    i integer, b boolean, s string, B byte. Parameters beyond the signature are ignored (as an
    instrument does); `defaults` are the values of the signature's last len(defaults) parameters
    when the request leaves them out. ParamError for too few parameters or a wrong type."""
    tokens = _split(params)[:len(signature)]  # surplus trailing parameters: ignored
    missing = len(signature) - len(tokens)
    if missing > len(defaults):
        raise ParamError(f"{len(tokens)} parameters, expected {len(signature) - len(defaults)}"
                         + (f" to {len(signature)}" if defaults else ""))
    values = [_parse_value(t, k) for t, k in zip(tokens, signature)]
    if missing:
        values.extend(defaults[len(defaults) - missing:])
    return values


# printf formats of the doubles' precisions (COM_SetDoublePrecision: 0 .. 15)
_FIXED = tuple(f"%.{p}f" for p in range(16))


def _format_value(value, precision: int) -> str:
    kind = type(value)
    if kind is float:   # the common case first: no chain of isinstance on the request path
        if not math.isfinite(value):
            raise ValueError(f"a GeoCOM reply cannot carry {value}")
        return format_double(value, precision)
    if kind is int:
        return str(value)
    if kind is bool:
        return "1" if value else "0"
    if isinstance(value, bytes):   # a block of bytes (FTR_Download): a string of hex digits
        return '"' + value.hex().upper() + '"'
    if isinstance(value, Byte):
        return f"'{int(value):02X}'"
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"a GeoCOM reply cannot carry {value}")
        return format_double(float(value), precision)
    if isinstance(value, str):
        return format_string(value)
    raise TypeError(f"cannot send {type(value).__name__} over GeoCOM")


def format_double(value: float, precision: int = 15) -> str:
    """A double as an instrument sends it: rounded to `precision` decimals, trailing zeros
    dropped but one (``1013.25``, ``12.0``, ``0.0``; a negative zero is ``0.0``)."""
    text = (_FIXED[precision] if 0 <= precision < len(_FIXED) else f"%.{precision}f") % value
    if precision > 0:
        text = text.rstrip("0")
        if text[-1] == ".":
            text += "0"
    else:
        text += ".0"
    if text[0] == "-" and not text.strip("-0."):   # rounded to zero: never -0.0
        return "0.0"
    return text


def format_string(value: str) -> str:
    """A string in double quotes with the manual's escapes: ``\\xHH`` for every character that is
    not printable ASCII, for the quote and the backslash (UTF-8 bytes above U+007F)."""
    out = []
    for ch in value:
        if ch in _PLAIN:
            out.append(ch)
        else:
            out.extend(f"\\x{b:02X}" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


def format_reply(comcode: int, trid: int, rc: int, values: Sequence = (), *, precision: int = 15,
                 crc: bool = False) -> bytes:
    """One reply line, with CR LF."""
    if values:
        tail = ":%d," % rc + ",".join([_format_value(v, precision) for v in values])
    else:
        tail = ":%d" % rc
    head = "%%R1P,%d,%d" % (comcode, trid)
    if crc:
        head += ",%d" % crc16_arc((head + tail).encode("ascii"))
    return (head + tail + "\r\n").encode("ascii")
