"""Parsing and formatting like an instrument: surplus trailing parameters accepted, missing
optional ones defaulted, a leading LF tolerated, doubles without trailing zeros, strings with the
manual's \\xHH escapes, every double bounded; the start-up, beep and power calls client programs
send as harmless successes (geocompy as the client); a failing procedure answers a code.
"""

import math
import random
import socket

import numpy as np

import pytest

import rtsceres
from rtsceres.geocom import ReturnCode
from rtsceres.geocom.instrument import ServedInstrument
from rtsceres.geocom.parameters import MAX_ANGLE, MAX_DOUBLE
from rtsceres.geocom.server import GeoComServer
from rtsceres.geocom.wire import ParamError, crc16_arc, format_double, format_reply, format_string, parse_params

geocompy = pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402


def _served(**kw):
    scene = rtsceres.Scene()
    scene.add("P1", (0.0, 40.0, 0.0))
    return ServedInstrument(rtsceres.VirtualRTS.preset("ideal", scene=scene), **kw)


# --------------------------------------------------------------------------- formats


@pytest.mark.parametrize("value, text", [
    (1013.25, "1013.25"), (12.0, "12.0"), (0.0, "0.0"), (-0.0, "0.0"), (-1e-20, "0.0"),
    (0.658e-6, "0.000000658"), (math.pi, "3.141592653589793"), (-2.5, "-2.5"), (1e20, "100000000000000000000.0"),
])
def test_doubles_go_out_without_trailing_zeros(value, text):
    assert format_double(value) == text


def test_doubles_round_to_the_precision_and_read_back():
    assert format_double(math.pi, 4) == "3.1416" and format_double(2.0, 0) == "2.0"
    rng = random.Random(11)
    for _ in range(500):
        x = rng.uniform(-1e6, 1e6) * 10.0 ** rng.randint(-12, 0)
        assert abs(float(format_double(x)) - x) <= 5e-16 * 1.0001 + abs(x) * 1e-16  # 15 decimals
        assert "e" not in format_double(x)


def test_strings_carry_the_manuals_hex_escapes_and_read_back():
    assert format_string('TS16 "R500"') == '"TS16 \\x22R500\\x22"'
    assert format_string("a\\b\n") == '"a\\x5Cb\\x0A"'
    assert format_string("Zürich") == '"Z\\xC3\\xBCrich"'
    for text in ['TS16 "R500"', "a\\b\n", "Zürich", "plain"]:
        assert parse_params(format_string(text), "s") == [text]
    assert parse_params('"a\\"b"', "s") == ['a"b']  # a backslash before the character itself


def test_a_reply_never_carries_a_nan_or_a_foreign_type():
    with pytest.raises(ValueError):
        format_reply(0, 1, 0, (float("nan"),))
    with pytest.raises(TypeError):
        format_reply(0, 1, 0, (np.int64(3),))


# --------------------------------------------------------------------------- parameters


def test_surplus_trailing_parameters_are_accepted_as_an_instrument_does():
    served = _served()
    assert served.handle(b"%R1Q,0,1:1,2,3") == b"%R1P,0,1:0\r\n"  # COM_NullProc with three extra
    assert served.handle(b"%R1Q,2107,2:1,0,0") == served.handle(b"%R1Q,2107,2:1")
    assert served.handle(b'%R1Q,2020,3:2,"x",0.5') == b"%R1P,0,3:0\r\n"
    assert served.handle(b"%R1Q,2021,4:") == b"%R1P,0,4:0,2\r\n"


def test_missing_optional_parameters_take_the_manuals_defaults():
    served = _served()
    assert served.handle(b"%R1Q,9027,1:0.5,1.5") == b"%R1P,0,1:0\r\n"  # AUT_NORMAL, no ATR, bDummy
    assert served.handle(b"%R1Q,2107,2:1") == b"%R1P,0,2:0,0.5,1.5\r\n"
    assert served.handle(b"%R1Q,9028,3:") == b"%R1P,0,3:0\r\n"  # ulyxes' ChangeFaceMsg
    hz, v = (float(x) for x in served.handle(b"%R1Q,2107,4:1").decode().strip().split(":")[1].split(",")[1:])
    assert hz == pytest.approx(0.5 + math.pi) and v == pytest.approx(2 * math.pi - 1.5)
    assert served.handle(b"%R1Q,2108,5:1") == b"%R1P,0,5:2\r\n"  # a wait time and no mode: no default


def test_a_leading_lf_is_tolerated():
    served = _served()
    assert served.handle(b"\n%R1Q,0,7:") == b"%R1P,0,7:0\r\n"
    with GeoComServer(served, port=0) as server:
        with socket.create_connection(("127.0.0.1", server.port), timeout=5) as s:
            s.sendall(b"\n%R1Q,0,8:\r\n")
            assert s.recv(100) == b"%R1P,0,8:0\r\n"


@pytest.mark.parametrize("line", [
    b"%R1Q,9027,1:1e308,1e308,0,0,0", b"%R1Q,9027,1:-1e308,1.0,0,0,0",
    b"%R1Q,9027,1:100.0,1.0,0,0,0", b"%R1Q,2113,1:1e16", b"%R1Q,2019,1:1e300,0,0",
])
def test_doubles_beyond_their_bounds_answer_ivparam_and_leave_the_state(line):
    served = _served()
    before = served.handle(b"%R1Q,2107,9:1")
    assert served.handle(line) == b"%R1P,0,1:2\r\n"
    assert served.handle(b"%R1Q,2107,9:1") == before


def test_bounds_are_those_stated():
    assert parse_params(f"{MAX_ANGLE - 1e-9},0", "ff")  # within: parses
    with pytest.raises(ParamError):
        parse_params("x", "f")
    assert MAX_DOUBLE >= 1e10  # every coordinate and distance GeoCOM carries fits


# --------------------------------------------------------------------------- start-up calls


START_UP = [  # (request, expected reply) of the calls client programs make while setting up
    (b"%R1Q,20001:50", b"%R1P,0,0:0\r\n"),  # IOS_BeepOn (openadms-node's TM30 "beepOn")
    (b"%R1Q,20000:", b"%R1P,0,0:0\r\n"),  # IOS_BeepOff
    (b"%R1Q,11003:", b"%R1P,0,0:0\r\n"),  # BMM_BeepNormal
    (b"%R1Q,11004:", b"%R1P,0,0:0\r\n"),  # BMM_BeepAlarm (openadms-node's "doBeep")
    (b"%R1Q,2153:0,0,0,0,0", b"%R1P,0,0:0\r\n"),  # TMC_SetGeoPpm as openadms-node's TM30 sends it
    (b"%R1Q,2153:0,3,0,0,0", b"%R1P,0,0:2\r\n"),  # a scale factor of 3: out of range
    (b"%R1Q,2016:1,1,1,1", b"%R1P,0,0:0\r\n"),  # TMC_SetAngSwitch (openadms-node "enableAngleCorrection")
    (b"%R1Q,2090:1", b"%R1P,0,0:0\r\n"),  # TMC_SetRefractiveMethod
    (b"%R1Q,2030:1,6378000,0.13", b"%R1P,0,0:0\r\n"),  # TMC_SetRefractiveCorr (ulyxes SetRefCorrMsg)
    (b"%R1Q,2031:", b"%R1P,0,0:0,1,6378000.0,0.13\r\n"),
    (b"%R1Q,111:1", b"%R1P,0,0:0\r\n"),  # COM_SwitchOnTPS
    (b"%R1Q,112:0", b"%R1P,0,0:0\r\n"),  # COM_SwitchOffTPS: the server keeps serving
    (b"%R1Q,1059:3", b"%R1P,0,0:0\r\n"),  # EDM_SetEglIntensity
    (b"%R1Q,1058:", b"%R1P,0,0:0,3\r\n"),
    (b"%R1Q,5039:", b"%R1P,0,0:0,100,1,1\r\n"),  # CSV_CheckPower: full, on external power
]


def test_start_up_calls_are_harmless_successes():
    served = _served()
    for request, expected in START_UP:
        assert served.handle(request) == expected, request
    assert served.handle(b"%R1Q,0:") == b"%R1P,0,0:0\r\n"  # still on


def test_start_up_calls_through_geocompy():
    with GeoComServer(_served(), port=0) as server, open_socket("127.0.0.1", server.port, "tcp", timeout=5) as conn:
        tps = GeoCom(conn)
        for call in (lambda: tps.bmm.beep_start(60), tps.bmm.beep_stop, tps.bmm.beep_normal, tps.bmm.beep_alarm,
                     lambda: tps.tmc.set_refractive_correction(True), lambda: tps.tmc.set_refractive_method(2),
                     lambda: tps.tmc.set_geometric_correction_ppm(False, 0.9996, 500000.0, 0.0, 0.0),
                     lambda: tps.edm.set_guidelight_intensity("HIGH"), lambda: tps.com.switch_on("REMOTE")):
            assert call().error == GeoComCode.OK
        power = tps.csv.check_power()
        assert power.error == GeoComCode.OK and power.params[0] == 100 and power.params[1].name == "EXTERNAL"
        assert tps.tmc.get_refractive_correction().params == (True, 6378000.0, 0.13)
        assert tps.tmc.get_refractive_method().params == 2
        assert tps.tmc.get_geometric_correction_ppm().params == (False, 0.9996, 500000.0, 0.0, 0.0)
        stamp = tps.csv.get_datetime_precise()
        assert stamp.error == GeoComCode.OK and stamp.params.year >= 2024


# --------------------------------------------------------------------------- faults of procedures


@pytest.mark.parametrize("fault", [KeyError("x"), TypeError("y"), ZeroDivisionError(), RuntimeError("core"),
                                   AttributeError("z"), MemoryError()])
def test_a_procedure_that_fails_answers_undefined_and_the_instrument_goes_on(fault):
    served = _served()

    def broken():
        raise fault
    served._table[4242] = ("BROKEN", "", broken)
    assert served.handle(b"%R1Q,4242,5:") == b"%%R1P,0,5:%d\r\n" % ReturnCode.UNDEFINED
    assert served.handle(b"%R1Q,0,6:") == b"%R1P,0,6:0\r\n"
    served._table[4243] = ("FOREIGN", "", lambda: (object(),))
    assert served.handle(b"%R1Q,4243,7:") == b"%R1P,0,7:27\r\n"  # an unsendable value: NA


def test_repeated_lines_answer_as_the_first_and_the_parse_cache_is_bounded():
    from rtsceres.geocom.instrument import PARSE_CACHE

    s = _served()
    bad = b"%R1Q,9027:x,1.0"
    assert s.handle(bad) == s.handle(bad) == b"%R1P,0,0:2\r\n"   # IVPARAM every time
    assert s.handle(b"%R1Q,9027:0.5,1.5") == b"%R1P,0,0:0\r\n"
    first = s.handle(b"%R1Q,2107:0")
    assert s.handle(b"%R1Q,9027:1.0,1.5") == b"%R1P,0,0:0\r\n"
    assert s.handle(b"%R1Q,2107:0") != first   # the same line reads the new state
    line = b"%R1Q,5003,7:"
    body = b"%R1Q,5003,7:"
    with_crc = b"%R1Q,5003,7," + str(crc16_arc(body)).encode() + b":"
    replies = {s.handle(with_crc) for _ in range(3)}
    assert len(replies) == 1 and replies.pop().count(b",") == 4   # %R1P,0,7,CRC:0,<number>
    assert s.handle(line).count(b",") == 3
    for k in range(PARSE_CACHE + 10):
        s.handle(b"%R1Q,2113:" + str(k * 1e-3).encode())
    assert len(s._parsed) <= PARSE_CACHE
    assert s.handle(b"%R1Q,65000:") == b"%R1P,3081,0:0\r\n"
