"""The paper's parameter tables for a KinematicModel.

- Table 1 layout: one row per DH joint, (alpha_i, a_i, gamma_i, d_i) with gamma_i written as
  "phi + offset" / "theta + offset".
- Table 2 layout: base and tool transforms as ZYX Euler angles and translations
  (alpha, beta, gamma, t_x, t_y, t_z), R = Rz(gamma) Ry(beta) Rx(alpha) (eq. 83).
Radians and metres.
"""

from __future__ import annotations

from typing import Sequence

from rtsceres import _core
from rtsceres.units import from_radians

CONTROL_NAMES = ("phi", "theta")


def dh_rows(model) -> list[dict]:
    """Table 1 rows: joint, alpha, a, gamma_offset, d (and the control the joint turns with)."""
    rows = []
    for i, j in enumerate(model.joints):
        control = CONTROL_NAMES[i] if i < len(CONTROL_NAMES) else f"q{i + 1}"
        rows.append({"joint": i + 1, "control": control, "alpha": j.alpha, "a": j.a,
                     "gamma_offset": j.gamma_offset, "d": j.d})
    return rows


def transform_rows(model) -> list[dict]:
    """Table 2 rows: the base M_B and every tool M_T as (alpha, beta, gamma, tx, ty, tz)."""
    items = [("M_B", model.base)] + [(f"M_T({name})", T) for name, T in sorted(model.tools.items())]
    rows = []
    for name, T in items:
        alpha, beta, gamma, tx, ty, tz = _core.matrix_to_euler_pose(T)
        rows.append({"transform": name, "alpha": alpha, "beta": beta, "gamma": gamma, "tx": tx, "ty": ty, "tz": tz})
    return rows


def _fmt(x: float, digits: int) -> str:
    return f"{x:.{digits}g}" if abs(x) >= 1e-300 else "0"


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(":---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def format_dh_table(model, digits: int = 6, angle_unit: str = "rad") -> str:
    """Table 1 as Markdown, angles in `angle_unit` (see rtsceres.units)."""
    rows = []
    for r in dh_rows(model):
        offset = from_radians(r["gamma_offset"], angle_unit)
        gamma = r["control"] if offset == 0 else f"{r['control']} {'-' if offset < 0 else '+'} {_fmt(abs(offset), digits)}"
        rows.append([str(r["joint"]), _fmt(from_radians(r["alpha"], angle_unit), digits), _fmt(r["a"], digits), gamma,
                     _fmt(r["d"], digits)])
    u = angle_unit
    return _markdown(["joint", f"alpha_i [{u}]", "a_i [m]", f"gamma_i [{u}]", "d_i [m]"], rows)


def format_transform_table(model, digits: int = 6, angle_unit: str = "rad") -> str:
    """Table 2 as Markdown, angles in `angle_unit` (see rtsceres.units)."""
    rows = [[r["transform"]] + [_fmt(from_radians(r[k], angle_unit), digits) for k in ("alpha", "beta", "gamma")]
            + [_fmt(r[k], digits) for k in ("tx", "ty", "tz")] for r in transform_rows(model)]
    u = angle_unit
    return _markdown(["transform", f"alpha [{u}]", f"beta [{u}]", f"gamma [{u}]", "t_x [m]", "t_y [m]", "t_z [m]"],
                     rows)
