"""Shared tolerances and helpers of the Python tests (``from conftest import EXACT, perturb``). Each tolerance is justified here once;
a test file that needs a different bound defines its own, with its own justification."""

import os
import socket

import numpy as np
import pytest
from hypothesis import settings

import rtsceres
from rtsceres.common.units import to_radians

# Hypothesis's per-example deadline (200 ms by default) is a timing assert: on a loaded machine
# (xdist workers beside other work) a 2 ms example took 889 ms and failed as "flaky". Speed is
# measured in benchmarks/, never asserted in a test.
settings.register_profile("rtsceres", deadline=None)
settings.load_profile("rtsceres")

# geocompy's GeoCom() pauses 1 s after its connection check (COM_NullProc) and before a retry: a
# courtesy to slow serial links, during which it sends nothing. The clients these tests run in
# process against the loopback server go on at once; their requests are the same, only sooner
# (which a server that needed the pause would fail). Without this, a run spends ~150 s of its
# workers' time asleep.
try:
    import geocompy.geo as _geocompy_geo
except ImportError:  # the geocom extra is not installed: its tests skip themselves
    pass
else:
    _geocompy_geo.sleep = lambda seconds: None

#: Noise-free, extraction and refinement reproduce the instrument to 1e-9 m or better over the
#: whole control space, at distances up to 100 m (docs/design.md "Exactness"; the paper reports
#: 8e-4 m). Measured worst cases are ~6e-11 m, so a lost digit anywhere fails.
EXACT = 1e-9

#: A handful of rigid products and closed-form inverses on coordinates up to ~2 m: a few ulps
#: (eps = 2.2e-16) of 2.
ROUND_OFF = 1e-14

#: The truth (C++ DH chain) against the virtual instrument (numpy lines and Rodrigues) at
#: d <= 100 m: two independent 64-bit constructions, each a few ulps of 100 m (measured worst case
#: 1.1e-13 m).
TRUTH_TOL = 1e-12

ARCSEC = to_radians(1.0, "arcsec")
MGON = to_radians(1.0, "mgon")

#: Draws for a sample standard deviation: its relative standard error is 1 / sqrt(2 n) = 0.5 %
#: for n = 20000, so STD_RTOL = 4 % is 8 standard errors.
N_SAMPLES = 20000
STD_RTOL = 0.04


def perturb(model, rng, *, length, angle, joints=True):
    """A copy of `model` with the base and every tool moved by a rigid transform of up to `angle`
    rad per ZYX Euler angle and `length` m per coordinate (in their own frames), and with
    joints=True every DH parameter of every joint by up to `length` / `angle`: the start of a
    refinement that is off like a geometric extraction's error."""

    def small_pose():
        return rtsceres.euler_pose_to_matrix(np.concatenate([rng.uniform(-angle, angle, 3),
                                                             rng.uniform(-length, length, 3)]))

    model_joints = model.joints
    if joints:
        model_joints = [rtsceres.DHJoint(d=j.d + rng.uniform(-length, length),
                                         gamma_offset=j.gamma_offset + rng.uniform(-angle, angle),
                                         a=j.a + rng.uniform(-length, length),
                                         alpha=j.alpha + rng.uniform(-angle, angle)) for j in model.joints]
    return rtsceres.KinematicModel(base=model.base @ small_pose(), joints=model_joints,
                                   tools={k: T @ small_pose() for k, T in model.tools.items()},
                                   cameras=model.cameras)



def sensor_truth(model) -> dict:
    """The sensor terms of `model` by their refinement names, read off its own attributes (lens
    in OpenCV's order, encoder (cos, sin) per harmonic, EDM scale and cyclic terms)."""
    values = dict(zip(("camera.cam." + k for k in ("k1", "k2", "p1", "p2", "k3")), model.cameras["cam"].distortion))
    for j, enc in enumerate(model.encoders, start=1):
        for h in enc.harmonics:
            values[f"encoder.joint{j}.h{h.harmonic}.cos"] = h.cos_coefficient
            values[f"encoder.joint{j}.h{h.harmonic}.sin"] = h.sin_coefficient
    values.update({"edm.scale_ppm": model.edm.scale_ppm, "edm.cyclic_cos": model.edm.cyclic_cos,
                   "edm.cyclic_sin": model.edm.cyclic_sin})
    return values


def child_env(**extra):
    """The environment for a child interpreter that must import the same rtsceres as this test
    process: the source tree in development (PYTHONPATH=python), the installed package in CI.
    The source tree alone is not enough: the compiled extension lives in the installed package."""
    package_parent = os.path.dirname(os.path.dirname(os.path.abspath(rtsceres.__file__)))
    path = os.pathsep.join(p for p in (package_parent, os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, PYTHONPATH=path, **extra)


def geocom_connect(port: int, timeout: float = 5.0):
    """A raw TCP connection to a GeoCOM server on 127.0.0.1 (no Nagle delay on the requests)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def geocom_ask(sock, line: bytes) -> bytes:
    """Send one request line and read its reply up to CR LF (the socket's timeout bounds the wait)."""
    sock.sendall(line)
    data = b""
    while not data.endswith(b"\r\n"):
        chunk = sock.recv(4096)
        assert chunk, "server closed the connection"
        data += chunk
    return data


@pytest.fixture(params=rtsceres.available_pose_kernels())
def pose_kernel(request):
    """Each pose-kernel variant this CPU runs, restoring the automatic choice afterwards."""
    rtsceres.set_pose_kernel(request.param)
    yield request.param
    rtsceres.set_pose_kernel("auto")
