"""The ``rtsceres`` command line."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

import rtsceres


def _demo(args: argparse.Namespace) -> int:
    """The paper's workflow on a virtual instrument: record, extract, simplify, evaluate."""
    driver = rtsceres.VirtualRTS.preset(args.preset) if args.seed is None else rtsceres.VirtualRTS.random(args.seed)
    print(f"rtsceres {rtsceres.__version__} - {driver!r}\n")
    recording = rtsceres.record(driver, n_per_joint=args.n_per_joint)
    print(f"recorded {recording.n_positions} control positions by the paper's protocol (Sec. 4): "
          f"{len(recording.edm_distances)} EDM distances, {len(recording.pixels)} pixels each\n")
    result = rtsceres.extract_features(recording)
    model = result.model
    print(f"joint axes: {result.constellation.relation}, distance {result.constellation.distance:.3g} m\n")
    print("Table 1 analogue - extracted DH parameters\n")
    print(rtsceres.format_dh_table(model))
    print("\nTable 2 analogue - extracted base and tool transforms (eq. 83: R = Rz(gamma) Ry(beta) Rx(alpha))\n")
    print(rtsceres.format_transform_table(model))
    simple = rtsceres.simplify(model)
    print("\nsimplified model (Sec. 4.1)\n")
    print(rtsceres.format_dh_table(simple))
    print()
    print(rtsceres.format_transform_table(simple))
    phi, theta = rtsceres.evaluation_grid()
    table = rtsceres.compare(driver, {"DH": model, "simplified": simple}, phi, theta)
    print(f"\nTable 4 analogue - model error over {phi.size} control positions "
          "(critical regions excluded; eq. 92/93, mean ± std)\n")
    print(rtsceres.format_comparison(table))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rtsceres", description=__doc__)
    parser.add_argument("--version", action="version", version=f"rtsceres {rtsceres.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the paper's workflow on a virtual instrument")
    demo.add_argument("--preset", default="plt300", help="virtual instrument preset (ideal, plt300)")
    demo.add_argument("--seed", type=int, default=None, help="use a random instrument with this seed instead")
    demo.add_argument("--n-per-joint", type=int, default=15, help="control positions per joint sweep")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ValueError as error:
        print(f"rtsceres: error: {error}", file=sys.stderr)
        return 2
