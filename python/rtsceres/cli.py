"""The ``rtsceres`` command line."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

import rtsceres


def _demo(args: argparse.Namespace) -> int:
    """The kernel on the simplified model of the paper (eq. 84-91)."""
    pi = np.pi
    model = rtsceres.KinematicModel(
        base=rtsceres.Rx(pi),
        joints=[rtsceres.DHJoint(gamma_offset=-pi / 2, alpha=pi / 2), rtsceres.DHJoint()],
        tools={"edm": rtsceres.Rz(pi) @ rtsceres.Ry(pi / 2) @ rtsceres.Rx(-pi / 2)},
    )
    phi, theta = np.meshgrid(np.linspace(0, 2 * pi, 60, endpoint=False), np.linspace(0.1, 0.75 * pi, 30))
    points = model.edm_point(phi, theta, 1.0)
    spherical = np.stack([np.sin(phi) * np.sin(theta), np.cos(phi) * np.sin(theta), np.cos(theta)], axis=-1)
    print("rtsceres", rtsceres.__version__, "- simplified RTS model of eq. 84-88")
    print("tool pose at phi = 0.3, theta = 1.1 (eq. 91: Rz(-phi) Rx(-theta)):")
    print(np.array2string(model.tool_pose("edm", 0.3, 1.1), precision=6, suppress_small=True))
    print(f"EDM points on a {phi.size}-pose grid vs spherical coordinates: max error "
          f"{np.abs(points - spherical).max():.2e} m")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rtsceres", description=__doc__)
    parser.add_argument("--version", action="version", version=f"rtsceres {rtsceres.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the demo workflow")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ValueError as error:
        print(f"rtsceres: error: {error}", file=sys.stderr)
        return 2
