"""Standard deviations of a refined model's instrument errors in surveying terms.

The errors (collimation, tilting-axis error, vertical index, standing-axis tilt, EDM constant,
eccentricity, axis offset, the camera's offset and rotation: `rtsceres.instrument.surveying_errors`)
are functions e(p) of several parameters p of the model at once, so their variances need the
parameters' covariance, not only their standard deviations. At the solution the refinement's
linear model (`rtsceres.calibration.linearisation`) gives the a-priori covariance of the free
parameters, Q = N^-1 (N the normal matrix under the stated sigmas: generalised least squares,
the solver's own standard deviations are sqrt(diag Q)); to first order

    Cov(e) = J Q J^T,    J = de / dp (central differences of `instrument_errors`),

with the parameter steps and perturbations of the Jacobian of the model points
(`rtsceres.calibration.point_jacobian`). The sensor terms (encoder harmonics, EDM scale and
cyclic error) are parameters themselves; their sigmas are in the sensor-term table.
"""

from __future__ import annotations

import dataclasses
import math
from typing import List, Optional

import numpy as np

from rtsceres.calibration.linearisation import linearise
from rtsceres.calibration.point_jacobian import _step, free_parameters, perturbed
from rtsceres.instrument.surveying_errors import ENCODER_FIELDS, InstrumentErrors, instrument_errors

__all__ = ["instrument_error_sigmas", "GEOMETRIC_FIELDS"]

#: The fields of `InstrumentErrors` that are functions of the geometry (not sensor terms).
GEOMETRIC_FIELDS = tuple(f.name for f in dataclasses.fields(InstrumentErrors)
                         if f.name not in ENCODER_FIELDS + ("edm_scale_ppm", "edm_cyclic"))
#: Fields whose difference is an angle that wraps (a direction, not an error angle).
_DIRECTIONS = ("vertical_axis_tilt_direction",)


def _vector(errors: InstrumentErrors) -> np.ndarray:
    return np.concatenate([np.atleast_1d(np.asarray(getattr(errors, name), dtype=float)) for name in GEOMETRIC_FIELDS])


def _wrap(delta: np.ndarray, layout: List[slice]) -> np.ndarray:
    for name, where in zip(GEOMETRIC_FIELDS, layout):
        if name in _DIRECTIONS:
            delta[where] = (delta[where] + math.pi) % (2.0 * math.pi) - math.pi
    return delta


def instrument_error_sigmas(result) -> Optional[InstrumentErrors]:
    """The standard deviations (radians, metres) of `instrument_errors(result.model)`, as an
    `InstrumentErrors` of sigmas (the sensor-term fields zero), from a generalised least-squares
    refinement (`rtsceres.optimize(..., noise=...)` in the fixed gauge). None for a refinement
    without the instrument's sigmas (ordinary least squares has no a-priori covariance)."""
    noise, start, observations = (getattr(result, k, None) for k in ("noise", "start", "observations"))
    if noise is None or start is None or observations is None:
        return None
    options = getattr(result, "options", None)
    rotations = options.rotations if options is not None else "manifold"
    names, rolls = free_parameters(result, rotations=rotations)
    N = linearise(result, observations, names=names, rolls=rolls, noise=noise, start=start,
                  rotations=rotations).normal
    Q = np.linalg.inv(0.5 * (N + N.T))
    model = result.model
    sizes = [np.atleast_1d(np.asarray(getattr(instrument_errors(model), n), dtype=float)).size
             for n in GEOMETRIC_FIELDS]
    layout = [slice(a, a + s) for a, s in zip(np.cumsum([0] + sizes[:-1]), sizes)]
    J = np.zeros((sum(sizes), len(names)))
    for c, name in enumerate(names):
        h = _step(name)
        plus = _vector(instrument_errors(perturbed(model, name, h, rotations, rolls)))
        minus = _vector(instrument_errors(perturbed(model, name, -h, rotations, rolls)))
        J[:, c] = _wrap(plus - minus, layout) / (2.0 * h)
    sigma = np.sqrt(np.maximum(np.einsum("im,mk,ik->i", J, Q, J), 0.0))
    values = {}
    for name, where, size in zip(GEOMETRIC_FIELDS, layout, sizes):
        values[name] = float(sigma[where][0]) if size == 1 and np.ndim(getattr(InstrumentErrors(), name)) == 0 \
            else tuple(sigma[where])
    return InstrumentErrors(**values)
