"""The measured points of a refinement, one entry per point, as `optimize_points` takes them.

`rtsceres.optimization.observations_from_recording` builds them from a recording,
`rtsceres.measurement_covariance.position_covariances` reads them, `rtsceres.zoom` joins those of
several recordings. The C++ core groups them into control positions (`rtsceres._core.group_positions`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import List, Sequence

import numpy as np

__all__ = ["Observations"]


@dataclass(frozen=True)
class Observations:
    """Point i was measured at controls (phi[i], theta[i]) (rad) as `measured[i]` (reference
    frame, m); it is the point `local[i]` (m) of tool `tool[i]`, weighs `weights[i]` and comes
    from recording row `row[i]` (one pointing of the instrument)."""

    phi: np.ndarray  # (n,)
    theta: np.ndarray  # (n,)
    tool: List[str]  # n names
    local: np.ndarray  # (n, 3)
    measured: np.ndarray  # (n, 3)
    weights: np.ndarray  # (n,)
    row: np.ndarray  # (n,) integers

    def __post_init__(self):
        n = np.shape(self.phi)[0] if np.ndim(self.phi) == 1 else -1
        shapes_ok = (
            n >= 0
            and np.shape(self.theta) == (n,)
            and len(self.tool) == n
            and np.shape(self.local) == (n, 3)
            and np.shape(self.measured) == (n, 3)
            and np.shape(self.weights) == (n,)
            and np.shape(self.row) == (n,)
        )
        if not shapes_ok:
            raise ValueError(
                "Observations: phi, theta, tool, weights and row must have one entry per point and local, "
                f"measured shape (n, 3); got phi {np.shape(self.phi)}, theta {np.shape(self.theta)}, "
                f"{len(self.tool)} tools, local {np.shape(self.local)}, measured {np.shape(self.measured)}, "
                f"weights {np.shape(self.weights)}, row {np.shape(self.row)}"
            )

    def __len__(self) -> int:
        return len(self.tool)

    @staticmethod
    def concatenate(parts: Sequence["Observations"]) -> "Observations":
        """The points of `parts` one after the other (rows as they are)."""
        if not parts:
            raise ValueError("no observations to concatenate")
        joined = {f.name: np.concatenate([np.asarray(getattr(p, f.name)) for p in parts])
                  for f in fields(Observations) if f.name != "tool"}
        return Observations(tool=[t for p in parts for t in p.tool], **joined)
