"""Real client programs' jobs against the served instrument: each program's own request sequence
for a typical job, written from its source (repository and file cited at each job), sent the way
that program sends it and read the way that program reads the reply.

None of the three programs is on PyPI (so none can be imported and run): each job is a list of
`Step` (the request the program sends, the check of the reply as the program parses it, and
what is not served yet). One job runs once per module against one server; every step is its own
test. A step the server does not serve yet is `xfail(strict=True)`: it turns into a failure the
day it is served, and the mark comes off. The steps are sent in the program's order whether or not
an earlier one succeeded, with the targets placed so that a failing step leaves the later ones'
pointing as it would be on success.
"""

from __future__ import annotations

import math
import os
import re
import socket
import time
from typing import Callable, List, NamedTuple, Optional

import pytest

import rtsceres
from rtsceres.geocom.server import GeoComServer

serial = pytest.importorskip("serial")  # pyserial: what ulyxes' SerialIface and the ROS node open

# The prism of every job: due north, level with the trunnion axis, 40 m away, where the served
# instrument points on start-up (Hz 0, V pi/2), so a step that does not move the motors leaves
# the next one aimed at it as a successful one would.
PRISM = (0.0, 40.0, 0.0)
DISTANCE = 40.0
# The ROS node's default prism type is the mini prism (BAP_SetPrismType 1, +17.5 mm): its job
# measures one, of a mini prism's aperture (m).
MINI_CONSTANT = 0.0175
MINI_APERTURE = 0.025
# Round-off of the reply's 15 decimals and of the ideal model's kinematics.
EXACT = 1e-9
# Seconds a program waits for a reply before it gives up (the ROS node's SerialRequest waits 3 s).
REPLY_TIMEOUT = 3.0


class Step(NamedTuple):
    request: str  # the line the program sends, without its line end
    check: Callable[[str], None]  # asserts on the reply as the program reads it
    unserved: Optional[str] = None  # why it fails today: xfail(strict=True)


def _scene(constant: Optional[float] = None):
    """P1: a point target of kind prism, or (`constant` given) a prism of that constant (m, Leica's)."""
    scene = rtsceres.Scene()
    if constant is None:
        scene.add("P1", PRISM)
    else:
        scene.add_prism("P1", PRISM, MINI_APERTURE, constant=constant)
    return scene


def _serve_serial(tmp_path, constant: Optional[float] = None, **kw):
    return GeoComServer(rtsceres.VirtualRTS.preset("ideal", scene=_scene(constant)), serial=str(tmp_path / "ttyGeoCOM"),
                        **kw)


def _run(job: List[Step], send: Callable[[str], str]) -> List[object]:
    """Each step's reply (or the exception its sending raised), in the program's order."""
    out = []
    for step in job:
        try:
            out.append(send(step.request))
        except Exception as error:  # a reply the program cannot read: that step's test fails
            out.append(error)
    return out


def _params(job: List[Step]):
    return [pytest.param(k, marks=pytest.mark.xfail(strict=True, reason=s.unserved) if s.unserved else (),
                         id=f"{k:02d}:{s.request.split(':')[0][5:]}") for k, s in enumerate(job)]


def _check(job, replies, k):
    reply = replies[k]
    if isinstance(reply, Exception):
        raise reply
    job[k].check(reply)


# =========================================================================== ROS node
# arpit6232/Leica_Total_Station_ROS, leica_ros/scripts/leica_node.py (LeicaNode.run,
# handleStopTracking, handleUpdateState, handleStartTracking, publishMeasurement, handleSetXAxis,
# handleMotorVelocity) over leica_ros/scripts/GeoCom.py (CreateRequest, SerialRequest,
# ResponseClass.setResponse). A serial line at 115200 baud; a request is
# "%R1Q,<rpc>:" + ",".join(str(arg)) + "\r\n" (Python's str of a float), the reply is whatever is
# waiting 25 ms after the first byte came, parsed as
#   words = reply.replace("'", "").strip().split(","); RC_COM = int(words[1]);
#   TrId, RC = words[2].split(":"); parameters = words[3:]


class RosReply(NamedTuple):
    rc_com: int
    rc: int
    parameters: list


def _ros_parse(text: str) -> RosReply:
    words = text.replace("'", "").strip().split(",")
    assert len(words) > 1, f"no reply: {text!r}"  # the node keeps RC 0 and an empty list: IndexError later
    tr_rc = words[2].split(":")
    int(tr_rc[0])
    return RosReply(int(words[1]), int(tr_rc[1]), words[3:])


def _ros_ok(text):
    r = _ros_parse(text)
    assert r.rc_com == 0 and r.rc == 0, text


def _ros_ignored(text):  # the node reads RC but does not act on it
    _ros_parse(text)


def _ros_power(text):  # handleUpdateState: battery_pct = int(p[0]); CSV_POWER_SOURCE[int(p[1])]
    r = _ros_parse(text)
    assert r.rc in (0, 16, 18), text
    assert 0 <= int(r.parameters[0]) <= 100 and int(r.parameters[1]) in (1, 2), text


def _ros_lock(expected):
    def check(text):  # MOT_LOCK_STATUS[int(parameters[0])]
        r = _ros_parse(text)
        assert int(r.parameters[0]) == expected, text
    return check


def _ros_name(text):
    r = _ros_parse(text)
    assert r.rc == 0 and r.parameters[0].startswith('"rtsceres'), text


def _ros_prism_type(text):  # BAP_PRISMTYPE[int(parameters[0])]
    r = _ros_parse(text)
    assert r.rc == 0 and 0 <= int(r.parameters[0]) <= 12, text


def _ros_measurement(text):  # publishMeasurement: phi = -float(p[0]), theta, radius; RC must be 0
    r = _ros_parse(text)
    assert r.rc == 0, text
    phi, theta, radius = -float(r.parameters[0]), float(r.parameters[1]), float(r.parameters[2])
    x, y, z = (math.sin(theta) * math.cos(phi) * radius, math.sin(theta) * math.sin(phi) * radius,
               math.cos(theta) * radius)
    assert math.isclose(math.hypot(x, y, z), DISTANCE, abs_tol=EXACT), text


def _ros_velocity(text):  # handleMotorVelocity: RC 1794 (not in OCONST) is "no biggie", others are reported
    assert _ros_parse(text).rc in (0, 1794), text


def _ros_update_state(locked: int) -> List[Step]:
    return [Step("%R1Q,5039:", _ros_power), Step("%R1Q,6021:", _ros_lock(locked))] + (
        [Step("%R1Q,1004:1", _ros_ok)] if locked != 1 else [])


def _ros_stop_tracking(locked: int) -> List[Step]:
    return [
        Step("%R1Q,6000:0", _ros_ignored),  # its MOT_StopController sends RPC 6000 (the manual's is 6002)
        Step("%R1Q,18005:0", _ros_ignored),
        Step("%R1Q,18007:0", _ros_ok),  # RC != 0: the node gives up here
        Step("%R1Q,6001:1", _ros_ok),  # MOT_StartController(MOT_OCONST)
        Step("%R1Q,2008:0,0", _ros_ok),
        Step("%R1Q,1004:1", _ros_ignored),
    ] + _ros_update_state(locked)


ROS_JOB: List[Step] = [
    # run(): the instrument's particulars, then the known state (handleStopTracking)
    Step("%R1Q,5004:", _ros_name),
    Step("%R1Q,5003:", _ros_ok),
] + _ros_stop_tracking(0) + [
    Step("%R1Q,6004:0.1,0.0", _ros_velocity),  # a joystick's cmd_vel (handleMotorVelocity)
    Step("%R1Q,2113:0", _ros_ok),  # handleSetXAxis: TMC_SetOrientation with its one argument 0
    # handleStartTracking with the default prism type 'mini_lp' (1)
    Step("%R1Q,18007:0", _ros_ignored),
    Step("%R1Q,18005:0", _ros_ignored),
] + _ros_update_state(0) + [
    Step("%R1Q,17009:", _ros_prism_type),
    Step("%R1Q,17008:1", _ros_ignored),
    Step(f"%R1Q,9029:{math.radians(5)},{math.radians(5)},0", _ros_ok),  # AUT_Search, str() of radians(5)
    Step(f"%R1Q,9037:{math.radians(5 / 2)},{math.radians(5 / 2)},0", _ros_ok),  # AUT_FineAdjust
    Step("%R1Q,18007:1", _ros_ignored),
    Step("%R1Q,9013:", _ros_ok),  # AUT_LockIn
    Step("%R1Q,2020:9", _ros_ignored),  # TMC_SetEdmMode(9)
    Step("%R1Q,2008:1,1", _ros_ignored),  # TMC_DoMeasure()
] + _ros_update_state(1) + [  # locked: isTracking, so the main loop measures
    Step("%R1Q,2108:5,1", _ros_measurement),
    Step("%R1Q,2108:5,1", _ros_measurement),
    Step("%R1Q,2108:5,1", _ros_measurement),
] + _ros_stop_tracking(0)  # svcStopTracking


@pytest.fixture(scope="module")
def ros_replies(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ros")
    with _serve_serial(tmp, MINI_CONSTANT) as server:
        ser = serial.Serial(server.path, baudrate=115200, timeout=REPLY_TIMEOUT)  # COM_OpenConnection

        def serial_request(request: str) -> str:  # GeoCom.SerialRequest(request)
            ser.read(ser.in_waiting)
            ser.write((request + "\r\n").encode())
            start = time.time()
            while ser.in_waiting == 0 and time.time() - start < REPLY_TIMEOUT:
                time.sleep(0.001)
            time.sleep(0.025)
            return "".join(chr(x) for x in bytearray(ser.read(ser.in_waiting)))

        try:
            yield _run(ROS_JOB, serial_request)
        finally:
            ser.close()


@pytest.mark.parametrize("k", _params(ROS_JOB))
def test_ros_leica_node_tracking_job(ros_replies, k):
    _check(ROS_JOB, ros_replies, k)


# =========================================================================== openadms-node
# dabamos/openadms-node, config/examples/totalstation.json, sensor "leicaTM30": the observations
# "beep", "initialize" and "getP1" in their requestsOrder, sent by modules/port.py (SerialPort:
# writes "request", reads up to "responseDelimiter" "\r\n") and matched with "responsePattern"
# (re.search; a named group returnCode != 0 is an error for ReturnCodeInspector). The patterns
# below are the configuration's own.

_RC = r"(?:%R1P,0,0:)(?P<returnCode>\d+)"


def _adms(pattern: str, **expect):
    def check(text):
        m = re.search(pattern, text)
        assert m is not None, f"{pattern!r} does not match {text!r}"
        groups = m.groupdict()
        rc = next(v for key, v in groups.items() if key.startswith("rc") or key == "returnCode")
        assert int(rc) == 0, text
        for key, test in expect.items():
            assert groups[key] is not None and test(groups[key]), (key, text)
    return check


_FULL = (r"(?:%R1P,0,0:)(?P<rcGetValues0>\d+)(?:,(?P<hz0>\d*\.?\d+),(?P<v0>\d*\.?\d+),"
         r"(?P<accuracyAngle0>-?\d*\.?\d+),(?P<crossInclination0>-?\d*\.?\d*),(?P<lengthInclination0>-?\d*\.?\d*),"
         r"(?P<accuracyInclination0>-?\d*\.?\d*),(?P<slopeDist0>\d*\.?\d*),(?P<distTime0>-?\d*))?")
_FACE = r"(?:%R1P,0,0:)(?P<rcGetFace0>\d+)(?:,(?P<face0>\d+))?"

OPENADMS_JOB: List[Step] = [
    Step("%R1Q,20001:50", _adms(_RC)),  # beepOn
    Step("%R1Q,20000:", _adms(_RC)),  # beepOff
    Step("%R1Q,11004:", _adms(_RC)),  # doBeep
    Step("%R1Q,5003:", _adms(_RC + r"(?:,(?P<sensorId>\d+))?", sensorId=str.isdigit)),
    Step("%R1Q,5004:", _adms(_RC + r'(?:,(?P<sensorName>"[\w\W]+"))?', sensorName=lambda n: "rtsceres" in n)),
    Step("%R1Q,5034:", _adms(_RC + r"(?:,(?P<release>\d+),(?P<version>\d+),(?P<subversion>\d+))?",
                             release=str.isdigit)),
    Step("%R1Q,5011:", _adms(_RC + r"(?:,(?P<internalTemperature>-?[\d+\.]+))?",
                             internalTemperature=lambda t: -40 < float(t) < 80)),
    Step("%R1Q,17021:0", _adms(_RC)),  # setEdmType
    Step("%R1Q,2148:0", _adms(_RC)),  # setAtmosphericPpm
    Step("%R1Q,2153:0,0,0,0,0", _adms(_RC)),  # setGeometricPpmCorrectionFaction
    Step("%R1Q,2016:1,1,1,1", _adms(_RC)),  # enableAngleCorrection
    Step("%R1Q,11004:", _adms(_RC)),  # doBeep
    # getP1: both faces of P1
    Step("%R1Q,9027:0.0,1.5811,2,1,0", _adms(r"(?:%R1P,0,0:)(?P<rcSetDirection>\d+)")),
    Step("%R1Q,2026:", _adms(_FACE, face0=lambda f: f == "0")),
    Step("%R1Q,2008:1,1", _adms(r"(?:%R1P,0,0:)(?P<rcMeasureDistance0>\d+)")),
    Step("%R1Q,2167:5000,1", _adms(_FULL, hz0=lambda hz: abs(float(hz)) < EXACT or abs(float(hz) - 2 * math.pi) < EXACT,
                                   slopeDist0=lambda d: abs(float(d) - DISTANCE) < EXACT, distTime0=lambda t: t != "")),
    Step("%R1Q,9028:1,1,0", _adms(r"(?:%R1P,0,0:)(?P<rcChangeFace>\d+)")),
    Step("%R1Q,2026:", _adms(_FACE, face0=lambda f: f == "1")),
    Step("%R1Q,2008:1,1", _adms(r"(?:%R1P,0,0:)(?P<rcMeasureDistance1>\d+)")),
    Step("%R1Q,2167:5000,1", _adms(_FULL, hz0=lambda hz: abs(float(hz) - math.pi) < EXACT,
                                   v0=lambda v: abs(float(v) - 1.5 * math.pi) < EXACT,
                                   slopeDist0=lambda d: abs(float(d) - DISTANCE) < EXACT)),
    Step("%R1Q,9028:1,1,0", _adms(r"(?:%R1P,0,0:)(?P<rcChangeFace>\d+)")),
]


def _line_reader(read: Callable[[int], bytes]) -> Callable[[], str]:
    def read_line() -> str:  # up to the response delimiter CR LF; an empty read is a timeout
        data = b""
        while not data.endswith(b"\r\n"):
            chunk = read(1)
            if not chunk:
                raise TimeoutError(f"no reply after {data!r}")
            data += chunk
        return data.decode("ascii")
    return read_line


@pytest.fixture(scope="module")
def openadms_replies(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("openadms")
    with _serve_serial(tmp) as server:
        ser = serial.Serial(server.path, baudrate=9600, timeout=REPLY_TIMEOUT)
        read_line = _line_reader(ser.read)

        def send(request: str) -> str:
            ser.write((request + "\r\n").encode("ascii"))
            return read_line()

        try:
            yield _run(OPENADMS_JOB, send)
        finally:
            ser.close()


@pytest.mark.parametrize("k", _params(OPENADMS_JOB))
def test_openadms_tm30_monitoring_job(openadms_replies, k):
    _check(OPENADMS_JOB, openadms_replies, k)


# =========================================================================== ulyxes
# zsiki/ulyxes: pyapps/measuretoprism.py (mode 4: lock with distance, EDM 'FAST') and
# pyapps/robot.py (an 'ATR' direction in both faces), through pyapi/totalstation.py (MoveRel,
# Move, Measure, GetMeasure, GetAngles, Coords, ChangeFace, SearchTarget) with the messages of
# pyapi/leicatps1200.py and pyapi/leicameasureunit.py (codes; f-strings of Python floats), sent by
# pyapi/serialiface.py (SerialIface: msg + "\r\n"; reads to "\r\n") and parsed by
# LeicaMeasureUnit.Result: re.split(":|,", answer), the RC at [3], values from [4] on.


def _uly(answer: str) -> List[str]:
    """Result's split; RC_COM ([1]) is asserted 0 as well: Result ignores it, so an unserved
    procedure (RC_COM 3081, RC 0) would pass for a success."""
    fields = re.split(":|,", answer.strip("\r\n"))
    assert fields[1] == "0", f"RC_COM {fields[1]}: {answer!r}"
    return fields


def _uly_ok(text):
    assert int(_uly(text)[3]) == 0, text


def _uly_angles(text):  # GETANGLES: hz [4], v [5], crossincline [8], lengthincline [9]
    a = _uly(text)
    assert int(a[3]) == 0, text
    float(a[4]), float(a[5]), float(a[8]), float(a[9])


# robot.py sets the atmosphere 1013.25 hPa, 12 degC dry and wet: saturated air, whose refractivity
# is 0.2-0.3 ppm below Leica's reference atmosphere (60 % humidity): its distances read that much
# long (the instrument applies the ppm it derives), and less than this bound (ppm).
ULYXES_ATM_PPM_BOUND = 0.5


def _uly_long_by_its_ppm(d: float) -> bool:
    return 0.0 < d - DISTANCE < DISTANCE * 1e-6 * ULYXES_ATM_PPM_BOUND


def _uly_measure(text):  # GETMEASURE: hz [4], v [5], distance [6]
    a = _uly(text)
    assert int(a[3]) == 0 and _uly_long_by_its_ppm(float(a[6])), text


def _uly_coords(text):  # COORDS: east [4], north [5], elev [6]
    a = _uly(text)
    assert int(a[3]) == 0, text
    e, n, h = float(a[4]), float(a[5]), float(a[6])
    assert _uly_long_by_its_ppm(math.hypot(e, n, h)), text


def _uly_atm(text):  # GETATMCORR: lambda [4] kept as text, pressure, dry, wet temperatures floats
    a = _uly(text)
    assert int(a[3]) == 0 and 0 < float(a[4]) < 1e-5 and 900 < float(a[5]) < 1100, text
    float(a[6]), float(a[7])


def _uly_refcorr(text):  # GETREFCORR: status [4], earthRadius [5], refractiveScale [6]
    a = _uly(text)
    assert int(a[3]) == 0 and float(a[5]) > 6e6 and 0 <= float(a[6]) < 1, text


def _uly_atr(expected):
    def check(text):  # GETATR: atrStatus = int([4])
        a = _uly(text)
        assert int(a[3]) == 0 and int(a[4]) == expected, text
    return check


_FACE2_V = 2 * math.pi - math.pi / 2

ULYXES_JOB: List[Step] = [
    # robot.py's start: wake up, atmosphere from the instrument and back
    Step("%R1Q,18006:", _uly_atr(0)),  # ts.GetATR(): "wake up instrument"
    Step("%R1Q,111:1", _uly_ok),  # ts.SwitchOn(1)
    Step("%R1Q,2029:", _uly_atm),  # GetAtmCorr
    Step(f"%R1Q,2028:{0.658e-6:.8f},1013.25,12.0,12.0", _uly_ok),  # SetAtmCorrMsg: lambda with .8f
    Step("%R1Q,2030:1,6378000.0,0.13", _uly_ok),  # SetRefCorr
    Step("%R1Q,2031:", _uly_refcorr),
    Step("%R1Q,2010:0.0,0.0,0.0,0.0", _uly_ok),  # SetStation(e, n, z, ih)
    Step("%R1Q,2113:0.0", _uly_ok),  # SetOri
    # measuretoprism.py mode 4 with EDM 'FAST'
    Step("%R1Q,2020:3", _uly_ok),  # SetEDMMode('FAST')
    Step("%R1Q,18007:0", _uly_ok),  # SetLock(0)
    Step("%R1Q,18005:1", _uly_ok),  # SetATR(1)
    Step("%R1Q,2003:0", _uly_angles),  # MoveRel(0, 0, 1): GetAngles ...
    Step(f"%R1Q,9027:{0.0},{math.pi / 2},0,1,0", _uly_ok),  # ... then Move(hz, v, atr=1)
    Step("%R1Q,2008:1,0", _uly_ok),  # Measure()
    Step("%R1Q,2108:15000,0", _uly_measure),  # GetMeasure()
    Step("%R1Q,18007:1", _uly_ok),  # SetLock(1)
    Step("%R1Q,9013:", _uly_ok),  # LockIn()
    Step("%R1Q,2008:1,0", _uly_ok),  # the loop: Measure(), GetMeasure()
    Step("%R1Q,2108:15000,0", _uly_measure),
    Step("%R1Q,2008:1,0", _uly_ok),
    Step("%R1Q,2108:15000,0", _uly_measure),
    Step("%R1Q,18007:0", _uly_ok),
    # robot.py: an 'ATR' direction, face I then face II, with coordinates (totalstation.Coords)
    Step("%R1Q,18005:1", _uly_ok),  # SetATR(1)
    Step("%R1Q,2020:2", _uly_ok),  # SetEDMMode('STANDARD')
    Step("%R1Q,17008:0", _uly_ok),  # SetPrismType(0)  ('ATR0')
    Step(f"%R1Q,9027:{0.0},{math.pi / 2},0,1,0", _uly_ok),  # Move(hz, v, 1)
    Step("%R1Q,2008:1,0", _uly_ok),
    Step("%R1Q,2108:15000,0", _uly_measure),
    Step("%R1Q,2003:0", _uly_angles),
    Step("%R1Q,2082:15000,0", _uly_coords),  # Coords()
    Step(f"%R1Q,9027:{math.pi},{_FACE2_V},0,1,0", _uly_ok),  # face II: hz + pi, 2 pi - v
    Step("%R1Q,2008:1,0", _uly_ok),
    Step("%R1Q,2108:15000,0", _uly_measure),
    Step("%R1Q,9028:", _uly_ok),  # ChangeFace(): no parameters at all
    Step("%R1Q,17020:", _uly_ok),  # SearchTarget(): no parameters at all
    Step("%R1Q,9051:1,0", _uly_ok),  # blindorientation.py: PowerSearch(1): the full turn finds P1
]


@pytest.fixture(scope="module")
def ulyxes_replies(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ulyxes")
    with _serve_serial(tmp) as server:
        ser = serial.Serial(server.path, baudrate=9600, timeout=REPLY_TIMEOUT)  # SerialIface defaults
        read_line = _line_reader(ser.read)

        def send(msg: str) -> str:  # SerialIface.Send: PutLine + GetLine
            ser.write((msg + "\r\n").encode("ascii", "ignore"))
            return read_line()

        try:
            yield _run(ULYXES_JOB, send)
        finally:
            ser.close()


@pytest.mark.parametrize("k", _params(ULYXES_JOB))
def test_ulyxes_robot_and_measuretoprism_job(ulyxes_replies, k):
    _check(ULYXES_JOB, ulyxes_replies, k)


# =========================================================================== over TCP, at once

def test_the_three_jobs_at_once_over_tcp_answer_every_request():
    """The three programs' request lines, interleaved on three TCP connections: every one answered
    with its own TrId-less reply, in order, and none dropped."""
    with GeoComServer(rtsceres.VirtualRTS.preset("ideal", scene=_scene()), port=0) as server:
        socks = [socket.create_connection(("127.0.0.1", server.port), timeout=5) for _ in range(3)]
        readers = [_line_reader(s.recv) for s in socks]
        jobs = [ROS_JOB, OPENADMS_JOB, ULYXES_JOB]
        for k in range(max(map(len, jobs))):
            for s, read, job in zip(socks, readers, jobs):
                if k < len(job):
                    s.sendall((job[k].request + "\r\n").encode())
                    assert read().startswith("%R1P,"), job[k].request
        for s in socks:
            s.close()

