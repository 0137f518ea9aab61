"""Refinement of a kinematic model from a `Recording` (paper Sec. 4.3, eq. 98-99).

`optimize(model, recording)` turns the recorded points into observations and calls the Ceres
solver of the C++ core (`rtsceres._core.optimize_points`): one bounded least-squares problem over
the base, DH and tool parameters, residual = model point - measured point for every point.

Which points enter the cost is the paper's evaluation method (Sec. 4.2, Table 3):

* method ``"A"``: only points on each tool's z ray: every EDM distance and, for the camera, the
  principal-point pixel (the rotations about the rays do not enter);
* method ``"B"`` (default): every recorded point: the shifted camera pixels also constrain the
  camera's rotation about its principal ray.

Tool-frame points: EDM ``(0, 0, d_j)`` of the distance reading d_j; camera ``cam_distance * r(u_j,
v_j)`` on the view ray of pixel (u_j, v_j), ``r = [x, y, 1] / |[x, y, 1]|`` with ``(x, y) =
undistort(K^-1 [u, v, 1])`` (eq. 96) through the model's camera: its K is fixed (paper footnote 10),
its lens distortion is part of the model. The recorded control angles and EDM distances are
readings; the model's encoder and EDM errors turn them into true angles and distances.

Beyond the rigid model of the paper, ``sensors="identified"`` (default) estimates with the
geometry every sensor term the recording identifies: the lens distortion (k1, k2, k3, p1, p2) of
the camera (a pixel grid over the image identifies it: ``record(..., image_grid=(nu, nv))``), the
encoder harmonics 1..``encoder_harmonics`` of each axis, the EDM scale (two or more distances)
and its cyclic error (when its unit length is known: ``edm_cyclic_wavelength``). Terms the
recording cannot see are held at the start's values and listed in ``result.identification``
(with each term's independence) and ``result.held``; with the noise given (``noise=``), so are
the terms the data do not distinguish from zero (``sensor_level``, `rtsceres.calibration.sensor_test`),
and ``result.identification`` gives each term's estimate, sigma, z and verdict; ``constant=["distortion"]`` (or "encoders",
"edm", "camera.cam.k3", "encoder.joint2.h2", ...) holds one by name; ``sensors="none"`` is the
paper's model. The recording is read by attribute (phi, theta, edm_distances, edm_points, pixels,
cam_distance, cam_points, camera), so any object with those fields works.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import operator
from typing import Iterable, Mapping, Optional

import numpy as np

from rtsceres import _core
from rtsceres._core import OptimizeOptions, OptimizeResult, optimize_points
from rtsceres.calibration.measurement_covariance import position_covariances
from rtsceres.calibration.observations import Observations
from rtsceres.calibration.refinement import Refinement
from rtsceres.calibration import sensor_test
from rtsceres.calibration.sensor_terms import term_value, with_terms

__all__ = ["optimize", "refinement_residuals", "observations_from_recording", "Observations", "OptimizeOptions", "OptimizeResult", "TOOLS",
           "METHODS"]

#: Tools a recording holds, by the model's tool names.
TOOLS = ("edm", "cam")
#: The paper's evaluation methods (Sec. 4.2): A = points on the tool rays only, B = all points.
METHODS = ("A", "B")

# A pixel whose view ray deviates from the principal ray by less than this (rad) counts as the
# principal point in method A: the ray of (cu, cv) is (0, 0, 1) to round-off; a pixel one step
# away deviates by 1/f ~ 1e-4 or more.
_PRINCIPAL_RAY_TOLERANCE = 1e-12


def _field(recording, name: str) -> np.ndarray:
    try:
        value = getattr(recording, name)
    except AttributeError:
        raise ValueError(f"recording has no field {name!r}; pass an rtsceres.Recording (or an object with its fields)") from None
    return np.asarray(value, dtype=float)


def _camera_rays(camera, pixels: np.ndarray) -> np.ndarray:
    """Unit view rays (Dp, 3) of `pixels` (Dp, 2): K^-1 [u v 1] normalised (eq. 96)."""
    return np.array([camera.ray(float(u), float(v)) for u, v in pixels]).reshape(-1, 3)


def observations_from_recording(
    recording,
    *,
    tools: Iterable[str] = TOOLS,
    method: str = "B",
    tool_weights: Optional[Mapping[str, float]] = None,
) -> Observations:
    """The `Observations` of a recording, point by point: for each control position its EDM
    points (in distance order), then its camera points (in pixel order); ``row`` is the recording
    row (one pointing of the instrument) a point comes from."""
    tools = tuple(tools)
    for t in tools:
        if t not in TOOLS:
            raise ValueError(f"tools must be a subset of {TOOLS}, got {t!r}")
    if not tools:
        raise ValueError(f"tools is empty; pass some of {TOOLS}")
    if len(set(tools)) != len(tools):
        raise ValueError(f"tools lists a tool twice: {tools}")
    if method not in METHODS:
        raise ValueError(f"method must be 'A' (points on the tool rays) or 'B' (all points), got {method!r}")
    weights_by_tool = dict(tool_weights or {})
    for t, w in weights_by_tool.items():
        if t not in tools:
            raise ValueError(f"tool_weights names {t!r}, which is not among tools {tools}")
        if not (np.isfinite(w) and w >= 0):
            raise ValueError(f"tool weight of {t!r} must be finite and >= 0, got {w!r}")

    phi = _field(recording, "phi").reshape(-1)
    theta = _field(recording, "theta").reshape(-1)
    n = phi.shape[0]
    if theta.shape != (n,):
        raise ValueError(f"recording.theta has shape {theta.shape}, phi has ({n},)")

    per_tool = []  # (name, local (D, 3), measured (n, D, 3))
    if "edm" in tools:
        d = _field(recording, "edm_distances").reshape(-1)
        pts = _field(recording, "edm_points")
        if pts.shape != (n, d.shape[0], 3):
            raise ValueError(f"recording.edm_points must have shape ({n}, {d.shape[0]}, 3), got {pts.shape}")
        local = np.zeros((d.shape[0], 3))
        local[:, 2] = d
        per_tool.append(("edm", local, pts))
    if "cam" in tools:
        pixels = _field(recording, "pixels").reshape(-1, 2)
        pts = _field(recording, "cam_points")
        if pts.shape != (n, pixels.shape[0], 3):
            raise ValueError(f"recording.cam_points must have shape ({n}, {pixels.shape[0]}, 3), got {pts.shape}")
        camera = getattr(recording, "camera", None)
        if camera is None or not hasattr(camera, "ray"):
            raise ValueError("recording.camera must be an rtsceres.CameraIntrinsics")
        rays = _camera_rays(camera, pixels)
        keep = np.arange(pixels.shape[0])
        if method == "A":
            keep = np.flatnonzero(np.linalg.norm(rays - [0.0, 0.0, 1.0], axis=1) <= _PRINCIPAL_RAY_TOLERANCE)
            if keep.size == 0:
                raise ValueError(
                    "method 'A' uses the camera's principal-point pixel, but recording.pixels does not contain "
                    f"(cu, cv) = ({camera.cu}, {camera.cv}); record it or use method 'B'"
                )
        local = float(_field(recording, "cam_distance")) * rays[keep]
        per_tool.append(("cam", local, pts[:, keep, :]))
        cam_pixels = pixels[keep]

    counts = [local.shape[0] for _, local, _ in per_tool]
    k = sum(counts)
    if k == 0:
        raise ValueError("the recording has no points for the selected tools")
    measured = np.concatenate([pts for _, _, pts in per_tool], axis=1).reshape(n * k, 3)
    local = np.tile(np.concatenate([loc for _, loc, _ in per_tool], axis=0), (n, 1))
    names = [name for name, loc, _ in per_tool for _ in range(loc.shape[0])]
    point_weights = np.array([float(weights_by_tool.get(name, 1.0)) for name in names])
    # The readings behind each tool-frame point (Observations.source): EDM distances, pixels.
    source, distance, pixel = [], [], []
    for name, loc, _ in per_tool:
        source += ["edm" if name == "edm" else "pixel"] * loc.shape[0]
        if name == "edm":
            distance.append(loc[:, 2])
            pixel.append(np.zeros((loc.shape[0], 2)))
        else:
            distance.append(np.full(loc.shape[0], float(_field(recording, "cam_distance"))))
            pixel.append(cam_pixels)
    return Observations(
        phi=np.repeat(phi, k),
        theta=np.repeat(theta, k),
        tool=names * n,
        local=local,
        measured=measured,
        weights=np.tile(point_weights, n),
        row=np.repeat(np.arange(n), k),
        source=source * n,
        distance=np.tile(np.concatenate(distance), n),
        pixel=np.tile(np.concatenate(pixel, axis=0), (n, 1)),
    )


def _d1_into_base(model):
    """The same model with d_1 moved into the base: M_B Tz(d_1) = (M_B Tz(d_1)) Tz(0).

    The fixed gauge holds d_1 (it duplicates the base translation along z_1), and only free
    parameters are bounded; left at the start's value, d_1 would shift where the bounded base
    translation has to be, and a start with a few millimetres of d_1 could put the instrument's
    true base outside the paper's +-1 cm. With d_1 = 0 the base carries the whole offset along
    z_1, which is what the bound is meant to limit. Forward kinematics are unchanged.
    """
    joints = model.joints
    if joints[0].d == 0.0:
        return model
    moved = model.copy()
    moved.base = model.base @ _core.Tz(joints[0].d)
    joints[0].d = 0.0
    moved.joints = joints
    return moved


def _pixels_without_camera_as_points(model, obs: Observations) -> Observations:
    """`obs` with the pixel points of tools the model has no camera for as tool-frame points."""
    missing = set(obs.tool) - set(model.cameras)
    # A pass over the points only where some tool without a camera has pixel points (an EDM has
    # none); the tools of the pixel points are gathered in C, without a Python step per point.
    # (operator.eq over two iterators: no bound-method call per point.)
    if missing and not missing.isdisjoint(
            itertools.compress(obs.tool, map(operator.eq, obs.source, itertools.repeat("pixel")))):
        source = ["point" if s == "pixel" and t in missing else s for s, t in zip(obs.source, obs.tool)]
        obs = dataclasses.replace(obs, source=source)
    return obs


def solve(model, obs: Observations, options: OptimizeOptions) -> OptimizeResult:
    """`optimize_points` on `obs`, its pixel points through the model's camera of their tool (a
    tool without one in the model takes them as the tool-frame points the recording's camera gave)."""
    obs = _pixels_without_camera_as_points(model, obs)
    return optimize_points(model, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                           options=options, **obs.solver_arguments())


def solver_options(options: Optional[OptimizeOptions] = None, fields: Optional[Mapping[str, object]] = None
                   ) -> OptimizeOptions:
    """`options` (default: OptimizeOptions()) with `fields` set, e.g. {"gauge": "free"}; unknown
    names raise TypeError, naming the closest field."""
    if options is None:
        options = OptimizeOptions()
    elif not isinstance(options, OptimizeOptions):
        raise TypeError(f"options must be an rtsceres.OptimizeOptions, got {type(options).__name__}")
    fields = dict(fields or {})
    check_int_options(fields)
    return options.replace(**fields)


def with_noise_covariances(options: OptimizeOptions, model, observations: Observations, noise) -> OptimizeOptions:
    """`options` with the ``position_covariances`` of `noise` (generalised least squares) when it
    is given; unchanged for noise None."""
    if noise is None:
        return options
    if options.position_covariances:
        raise ValueError("pass either noise= or position_covariances=, not both")
    return options.replace(position_covariances=position_covariances(model, observations, noise))


def _problem(caller: str, core_function: str, model, recording, tools, method, tool_weights, noise, options,
             fields):
    """(model, observations, options) of a refinement as `optimize` sets it up, for `optimize`
    and `refinement_residuals` alike: the recording's points, the solver options from `options`
    and the keyword `fields`, d_1 moved into the base for the fixed gauge, the noise's
    covariances."""
    obs = observations_from_recording(recording, tools=tools, method=method, tool_weights=tool_weights)
    if "weights" in fields:
        raise ValueError(f"{caller} weighs whole tools: pass tool_weights={{'cam': ...}}; for per-point weights call "
                         f"rtsceres._core.{core_function} with observations_from_recording(...)")
    opts = solver_options(options, fields)
    if opts.gauge == "fixed":
        model = _d1_into_base(model)
    return model, obs, with_noise_covariances(opts, model, obs, noise)


def optimize(
    model,
    recording,
    *,
    tools: Iterable[str] = TOOLS,
    method: str = "B",
    tool_weights: Optional[Mapping[str, float]] = None,
    noise=None,
    options: Optional[OptimizeOptions] = None,
    sensor_level: Optional[float] = sensor_test.FAMILY_LEVEL,
    **fields,
) -> Refinement:
    """Refine `model` against `recording` (paper Sec. 4.3).

    tools: which recorded tools enter the cost ("edm", "cam"); the model must have tools of
        these names.
    method: "A" (points on the tool rays) or "B" (all recorded points), see the module docstring.
    tool_weights: weight per tool, e.g. {"cam": 4.0}; default 1.
    noise: the instrument's noise (a `NoiseModel`, `GaussianNoise` or "survey"), for generalised
        least squares: each position's points are weighed by their covariance under that noise
        (`rtsceres.calibration.measurement_covariance`: shared pointing errors, EDM noise along the ray,
        pixel noise across it) and the standard deviations are the a-priori ones; then
        ``result.variance_factor`` near 1 (or below, see `SINGULARITY_FLOOR`) confirms the noise
        model. Give the noise's ``coordinate`` term for what the instrument model leaves out
        (target centring, refraction): without it some directions count as noise-free.
        Default: ordinary least squares, every point isotropic and independent.
    sensor_level: with sensors="identified" (the default), each identified sensor term is kept
        only where the data distinguish it from zero: backward elimination at |z| >= max(3,
        Bonferroni at this family-wise level), see `rtsceres.calibration.sensor_test`; None keeps
        every identified term (no test). No test on exact data, in the free gauge or with a
        robust loss.
    options: the solver's `OptimizeOptions` (default: its defaults); further keyword arguments
        set its fields for this call, e.g. gauge="free", loss="huber", constant=["joint1"] (see
        `OptimizeOptions` for every field, its meaning and its default; sensors="none" for the paper's
        rigid model, see the module docstring); and undetermined
        ("refuse": ValueError when the data cannot determine every free parameter, see
        `require_determined`; "accept").

    Returns a `Refinement`: the solver's `OptimizeResult` (every attribute; ``.model`` is the
    refined model, camera intrinsics unchanged) with ``identification`` giving each candidate
    sensor term's estimate, sigma, z and verdict (`rtsceres.calibration.refinement`).
    """
    undetermined = fields.pop("undetermined", "refuse")
    model, obs, opts = _problem("optimize", "optimize_points", model, recording, tools, method, tool_weights, noise,
                                options, fields)
    result = solve(model, obs, opts)
    require_determined(result, opts.gauge, undetermined)
    if sensor_level is not None and not 0.0 < sensor_level < 1.0:
        raise ValueError(f"sensor_level is a family-wise probability in (0, 1) or None, got {sensor_level!r}")
    return tested_sensor_terms(model, obs, opts, result, noise, sensor_level, undetermined)


def refinement_residuals(
    model,
    recording,
    *,
    tools: Iterable[str] = TOOLS,
    method: str = "B",
    tool_weights: Optional[Mapping[str, float]] = None,
    noise=None,
    parameters=None,
    options: Optional[OptimizeOptions] = None,
    **fields,
) -> dict:
    """The residuals of `optimize(model, recording, ...)` and their Jacobian by its free
    parameters, without solving (`rtsceres._core.refinement_residuals`: the Ceres refinement's own
    cost functions evaluated with their Jacobians, analytic or, with derivatives="automatic",
    Ceres's automatic differentiation).

    The same problem as `optimize` with the same arguments: the same points, weights, gauge
    (the fixed gauge with d_1 moved into the base, as there), held parameters and sensor terms
    identified at the start (without `optimize`'s significance test of them). Returns a dict:
    ``residuals`` (3n,), ``jacobian`` (3n, k), ``parameters`` (k,) in the solver's coordinates,
    ``parameter_names`` and ``held``; `parameters` (k,) evaluates there instead of at the start
    (e.g. a least-squares solver's iterate), see the core function's docstring for the coordinates.
    """
    model, obs, opts = _problem("refinement_residuals", "refinement_residuals", model, recording, tools, method,
                                tool_weights, noise, options, fields)
    obs = _pixels_without_camera_as_points(model, obs)  # as in solve()
    return _core.refinement_residuals(model, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                                      parameters=parameters, options=opts, **obs.solver_arguments())


def _verdicts(result, start, z_crit: float, at_drop=None, first=None) -> list:
    """SensorTermVerdict of every candidate of `result`; the terms the test held (`at_drop`:
    {name: (offset, sigma) when dropped}) with their values at the drop and their independence in
    the first fit's identification `first`."""
    at_drop = at_drop or {}
    independence = {e["name"]: e["independence"] for e in (first or [])}
    names = list(result.parameter_names)
    values = np.asarray(result.parameters)
    std = result.standard_deviations
    std = np.asarray(std) if std is not None else np.full(len(names), np.nan)
    out = []
    for entry in result.identification:
        name = entry["name"]
        held_value = term_value(start, name)
        ind = float(independence.get(name, entry["independence"]))
        if name in at_drop:
            offset, sigma = at_drop[name]
            out.append(sensor_test.SensorTermVerdict(name, held_value + offset, sigma, offset / sigma if sigma > 0
                                                     else float("nan"), False, "indistinguishable from zero", ind,
                                                     z_crit))
            continue
        i = names.index(name) if name in names else None
        estimate = float(values[i]) if i is not None else held_value
        sigma = float(std[i]) if i is not None and entry["estimated"] else float("nan")
        z = (estimate - held_value) / sigma if sigma > 0 else float("nan")
        reason = entry["reason"]
        if not entry["estimated"] and reason != "constant":
            reason = "not identified"
        out.append(sensor_test.SensorTermVerdict(name, estimate, sigma, z, bool(entry["estimated"]), reason, ind,
                                                 z_crit))
    return out


def _rms_residual(result, model_obs: Observations, noise) -> float:
    """RMS point residual (m) of the fit: from its cost for ordinary least squares (weighted),
    from the model points under generalised least squares (whose cost is whitened)."""
    if noise is None:
        w = float(np.sum(model_obs.weights[model_obs.weights > 0])) * 3.0
        return math.sqrt(2.0 * float(result.final_cost) / w) if w > 0 else 0.0
    from rtsceres.calibration.point_jacobian import model_points
    used = np.flatnonzero(model_obs.weights > 0)
    r = model_points(result.model, model_obs, used) - model_obs.measured[used]
    return float(np.sqrt(np.mean(r ** 2)))


def tested_sensor_terms(start, obs: Observations, opts: OptimizeOptions, result, noise, level: Optional[float],
                      undetermined: str = "refuse") -> Refinement:
    """`result` wrapped with its sensor-term verdicts, refitted with the terms the data do not
    distinguish from zero held at the start's values (`rtsceres.calibration.sensor_test`)."""
    wrap = dict(observations=obs, start=start, noise=noise, options=opts)
    candidates = [e["name"] for e in result.identification if e["estimated"] and e["reason"] == "identified"]
    a_priori = noise is not None or bool(opts.position_covariances)
    if (level is None or not candidates or not a_priori or opts.sensors != "identified" or opts.gauge != "fixed"
            or opts.loss != "none" or result.standard_deviations is None):
        return Refinement(result, _verdicts(result, start, float("nan")), **wrap)
    if _rms_residual(result, obs, noise) < sensor_test.EXACT_RESIDUAL:
        return Refinement(result, _verdicts(result, start, float("nan")), **wrap)
    z_crit = sensor_test.critical_z(len(candidates), level)
    first = result.identification
    names = list(result.parameter_names)
    std = np.asarray(result.standard_deviations)
    offsets = np.array([term_value(result.model, n) - term_value(start, n) for n in candidates])
    sigma = np.array([std[names.index(n)] for n in candidates])
    at_drop: dict = {}
    if np.all(np.abs(offsets) >= z_crit * sigma):
        return Refinement(result, _verdicts(result, start, z_crit), **wrap, z_crit=z_crit)
    # The sensor block of the covariance, from the Jacobian of the model points (the solver
    # reports standard deviations only); a posteriori (times the variance factor) without noise.
    from rtsceres.calibration.linearisation import linearise
    if noise is not None:  # a-priori: the structured inverse of the noise's covariances
        lin = linearise(result, obs, rotations=opts.rotations, noise=noise, start=start)
    else:  # the caller's covariances (a priori), or the weights (a posteriori)
        lin = linearise(result, obs, opts.position_covariances or None, rotations=opts.rotations)
    gls = noise is not None or bool(opts.position_covariances)
    Q = np.linalg.inv(lin.normal)
    idx = lin.index(candidates)
    Q_ss = Q[np.ix_(idx, idx)] * (1.0 if gls else float(result.variance_factor))
    dropped_idx, drop_values = sensor_test.eliminate(offsets, Q_ss, z_crit)
    dropped = [candidates[i] for i in dropped_idx]
    at_drop.update({candidates[i]: v for i, v in drop_values.items()})
    current = result
    while dropped:
        refit_start = with_terms(current.model, {n: term_value(start, n) for n in dropped})
        refit_opts = opts.replace(constant=list(opts.constant) + dropped)
        current = solve(refit_start, obs, refit_opts)
        require_determined(current, opts.gauge, undetermined)
        names = list(current.parameter_names)
        std = np.asarray(current.standard_deviations)
        # every term the refit estimates is tested, also one its identification now accepts
        kept = [e["name"] for e in current.identification
                if e["estimated"] and e["reason"] == "identified" and e["name"] not in dropped]
        z = {n: abs(term_value(current.model, n) - term_value(start, n)) / std[names.index(n)] for n in kept}
        weakest = min(z, key=z.get) if z else None
        if weakest is None or z[weakest] >= z_crit:
            break
        # not linear enough: go on one term at a time
        i = names.index(weakest)
        at_drop[weakest] = (term_value(current.model, weakest) - term_value(start, weakest), float(std[i]))
        dropped.append(weakest)
    return Refinement(current, _verdicts(current, start, z_crit, at_drop, first), **wrap,
                      test_held=dropped, z_crit=z_crit)


#: The fields of OptimizeOptions: the keyword options the solver takes (besides this module's own).
SOLVER_OPTIONS = tuple(name for name, value in vars(OptimizeOptions).items() if isinstance(value, property))

#: Integer options of the C++ solver (C++ ints) and their meaningful ranges.
INT_OPTIONS = {"max_iterations": (0, 1_000_000), "num_threads": (1, 1024)}


def check_int_options(options: Mapping[str, object]) -> None:
    """ValueError/TypeError naming an integer option that is not an integer in its range (the
    binding would otherwise answer with its whole signature)."""
    unknown = [k for k in options if k not in SOLVER_OPTIONS]
    if unknown and SOLVER_OPTIONS:
        close = difflib.get_close_matches(unknown[0], SOLVER_OPTIONS, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(SOLVER_OPTIONS)}"
        raise TypeError(f"optimize got an unknown option {unknown[0]!r}; {hint}")
    for key, (lo, hi) in INT_OPTIONS.items():
        if key not in options:
            continue
        value = options[key]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{key} must be an integer, got {type(value).__name__} {value!r}")
        if not lo <= value <= hi:
            raise ValueError(f"{key} must be in {lo}..{hi}, got {value}")


def require_determined(result: OptimizeResult, gauge: str, undetermined: str = "refuse") -> OptimizeResult:
    """`result`, unless the data left some of the free parameters undetermined (Jacobian rank
    below their number in the fixed gauge): then the solver was free to move those directions
    anywhere and its "convergence" says nothing about them, so ValueError, unless
    ``undetermined="accept"``. (In the free gauge a rank deficit is the gauge itself.)"""
    if undetermined not in ("refuse", "accept"):
        raise ValueError(f"undetermined must be 'refuse' or 'accept', got {undetermined!r}")
    if gauge == "fixed" and undetermined == "refuse" and result.rank < result.num_parameters:
        raise ValueError(
            f"the data determine only {result.rank} of the {result.num_parameters} free parameters (Jacobian rank "
            f"{result.rank}, condition {result.condition:.3g}, {result.num_positions} control positions): the refined "
            "model would be arbitrary in the other directions. Record both sweeps (rtsceres.record) or a grid, or "
            "hold parameters fixed with constant=[...]; undetermined='accept' returns the result anyway")
    return result
