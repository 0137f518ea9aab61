"""A calibration from a user's own recording, judged by the data alone (no truth instrument).

`calibrate(recording, noise=...)` runs the paper's workflow on a recording of a real (or served)
instrument: geometric extraction (Sec. 3.1), then the Ceres refinement of all parameters at once
(Sec. 4.3, eq. 98-99) weighed by the instrument's sigmas (generalised least squares,
``optimize(noise=...)``). Then it says what the data say, the only evidence a real instrument gives:

* residuals per observation group, r = model point - recorded point for every recorded point
  (EDM points at each recorded distance, eq. 11/74; camera points at each recorded pixel and ray
  length, eq. 12/96), split as Sec. 5 ("Alternative Error Formulation") proposes into their part
  along the ray from the tool origin (a distance error, metres) and across it (an angle: the
  perpendicular part over the distance from the tool origin, radians); their lengths |r| give
  eq. 92/93 (mean and unbiased standard deviation);
* the variance factor with its chi-square interval (rtsceres.calibration.statistics);
* with a second recording (`grid`), the refined model's errors on it: a cross-validation like
  Table 5's e_optimized,cross.

`assess(model, recording)` gives the same residuals for a model refined elsewhere (no
refinement, so no variance factor or standard deviations). The report of either is written by
rtsceres.reports.calibration_report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from rtsceres.calibration.evaluation import ErrorStats
from rtsceres.calibration.extraction import extract_features
from rtsceres.calibration.optimization import optimize
from rtsceres.calibration.statistics import refinement_statistics, variance_factor_check
from rtsceres.common.noise import NoiseModel

__all__ = ["GROUPS", "GroupResiduals", "Calibration", "observation_residuals", "check_recording", "calibrate",
           "assess", "MIN_SWEEP_POSITIONS"]

#: Observation groups: the recorded tools.
GROUPS = ("edm", "cam")
GROUP_TITLES = {"edm": "EDM points", "cam": "camera points"}
#: The circle fit of a joint sweep needs three positions (the paper records 15).
MIN_SWEEP_POSITIONS = 3


@dataclass(frozen=True)
class GroupResiduals:
    """Residuals of one observation group of a recording: N positions x K points.

    residual: (N, K, 3) model point - recorded point [m]; along: (N, K) its component along the
    unit ray from the tool origin to the model point [m] (Sec. 5's translational error); across:
    (N, K) the length of the rest over the distance from the tool origin [rad] (the angular error);
    reach: (N, K) that distance [m]; phi, theta: (N,) the recorded control readings [rad].
    """

    group: str
    phi: np.ndarray
    theta: np.ndarray
    residual: np.ndarray
    along: np.ndarray
    across: np.ndarray
    reach: np.ndarray

    @property
    def distance(self) -> np.ndarray:
        """|r| per point [m] (eq. 92's summands)."""
        return np.linalg.norm(self.residual, axis=-1)

    @property
    def stats(self) -> ErrorStats:
        """Eq. 92/93 and the maximum of |r|."""
        return ErrorStats.of(self.distance)

    @property
    def along_rms(self) -> float:
        return float(np.sqrt(np.mean(self.along ** 2)))

    @property
    def along_max(self) -> float:
        """The largest |along| [m]."""
        return float(np.max(np.abs(self.along)))

    @property
    def across_rms(self) -> float:
        return float(np.sqrt(np.mean(self.across ** 2)))

    @property
    def across_max(self) -> float:
        return float(np.max(self.across))

    @property
    def n_points(self) -> int:
        return int(self.along.size)


def _split(calc: np.ndarray, meas: np.ndarray, origin: np.ndarray):
    """(residual, along, across, reach) of model points `calc` against `meas`, rays from `origin`."""
    residual = calc - meas
    ray = calc - origin
    reach = np.linalg.norm(ray, axis=-1)
    unit = ray / reach[..., None]
    along = np.sum(residual * unit, axis=-1)
    across = np.linalg.norm(residual - along[..., None] * unit, axis=-1) / reach
    return residual, along, across, reach


def observation_residuals(model, recording) -> Dict[str, GroupResiduals]:
    """{group: GroupResiduals} of `model` at every point of `recording` (module docstring).

    Model points through the model's reading functions at the recorded readings: EDM
    ``edm_point(phi, theta, d)`` (its EDM and encoder errors removed from the readings), camera
    ``backproject(phi, theta, u, v, cam_distance)``; the tool origins from ``tool_pose`` at the
    same readings. Groups without points (a recording without camera points) are left out.
    """
    phi = np.asarray(recording.phi, dtype=float)
    theta = np.asarray(recording.theta, dtype=float)
    out = {}
    if np.asarray(recording.edm_points).shape[1]:
        calc = model.edm_point(phi[:, None], theta[:, None], np.asarray(recording.edm_distances)[None, :])
        origin = model.tool_pose("edm", phi, theta)[:, None, :3, 3]
        out["edm"] = GroupResiduals("edm", phi, theta, *_split(calc, np.asarray(recording.edm_points), origin))
    pixels = np.asarray(recording.pixels, dtype=float).reshape(-1, 2)
    if pixels.shape[0] and "cam" in model.tools:
        calc = model.backproject(phi[:, None], theta[:, None], pixels[None, :, 0], pixels[None, :, 1],
                                 float(recording.cam_distance))
        origin = model.tool_pose("cam", phi, theta)[:, None, :3, 3]
        out["cam"] = GroupResiduals("cam", phi, theta, *_split(calc, np.asarray(recording.cam_points), origin))
    return out


def _camera_key(camera) -> tuple:
    return (camera.fu, camera.fv, camera.cu, camera.cv, camera.skew)


def check_recording(recording, name: str = "the recording", *, sweeps: bool = True, reference=None,
                    reference_name: str = "the calibration recording") -> None:
    """ValueError, in one line that says what to change, for a recording the calibration cannot use:
    no camera points, no EDM points, missing or too short joint sweeps (with `sweeps`), or (with
    `reference`, the calibration recording) another camera than the reference's."""
    if np.asarray(recording.edm_points).shape[1] == 0:
        raise ValueError(f"{name} has no EDM points (no 'edm' rows): record the EDM at 1 m and 2 m at every "
                         "position (rtsceres record does)")
    if np.asarray(recording.pixels).reshape(-1, 2).shape[0] == 0:
        raise ValueError(f"{name} has no camera points (no 'cam' rows): the camera frame and the EDM's rotation "
                         "(eq. 62-82) need the principal point and the two pixels beside it at every position; "
                         "record them (rtsceres record does)")
    if sweeps:
        sweep = np.asarray(recording.sweep)
        face = np.asarray(getattr(recording, "face", np.ones_like(sweep)))
        for joint in (1, 2):
            n = int(np.sum((sweep == joint) & (face == 1)))
            if n == 0:
                raise ValueError(
                    f"{name} has no joint-{joint} sweep (no face-I positions with sweep = {joint}): the geometric "
                    "extraction needs the paper's two sweeps; record them with rtsceres record (a grid recording, "
                    "sweep 0, serves as --grid)")
            if n < MIN_SWEEP_POSITIONS:
                raise ValueError(
                    f"{name}'s joint-{joint} sweep has {n} position{'s' if n != 1 else ''}; its circle fit needs at "
                    f"least {MIN_SWEEP_POSITIONS} (the paper records 15): record more (rtsceres record --n-per-joint)")
    if reference is not None and _camera_key(recording.camera) != _camera_key(reference.camera):
        raise ValueError(f"{name} was recorded with another camera than {reference_name} (fu, fv, cu, cv or skew "
                         "differ): record both at the same zoom level")


@dataclass
class Calibration:
    """A model and what a recording (and optionally a second one) says about it.

    model: the model judged (the refined one after `calibrate`); geometric: the geometric
    extraction it started from (None after `assess`); result: the refinement's OptimizeResult
    (None after `assess`); noise: the NoiseModel that weighed it; residuals / grid_residuals:
    `observation_residuals` of `model` on the recording / the grid; geometric_residuals /
    geometric_grid_residuals: the same for the geometric extraction.
    """

    model: object
    recording: object
    residuals: Dict[str, GroupResiduals]
    recording_name: str = "recording"
    geometric: Optional[object] = None
    result: Optional[object] = None
    noise: Optional[NoiseModel] = None
    sensors: Optional[str] = None
    grid: Optional[object] = None
    grid_name: Optional[str] = None
    grid_residuals: Optional[Dict[str, GroupResiduals]] = None
    geometric_residuals: Optional[Dict[str, GroupResiduals]] = None
    geometric_grid_residuals: Optional[Dict[str, GroupResiduals]] = None
    time_s: float = 0.0  # extraction and refinement [s]
    options: dict = field(default_factory=dict)
    statistics: Optional[object] = None  # rtsceres.calibration.statistics.RefinementStatistics

    @property
    def refined(self) -> bool:
        return self.result is not None

    @property
    def variance_check(self):
        """The refinement's variance factor with its interval: the honest redundancy of `statistics`
        (directions without noise left out) where there are statistics, else residuals - parameters."""
        if self.statistics is not None:
            return self.statistics.variance_factor
        return variance_factor_check(self.result)


def _noise(noise) -> NoiseModel:
    model = NoiseModel.coerce(noise)
    if model is None or model.is_zero:
        raise ValueError("a calibration weighs the observations by the instrument's sigmas: pass noise='survey' "
                         "(a 1\" instrument) or a NoiseModel of its datasheet values (CLI: --noise survey or "
                         "--sigma-angle/--sigma-distance/--sigma-ppm/--sigma-pixel)")
    return model


def calibrate(recording, *, noise="survey", grid=None, sensors: str = "identified", method: str = "B",
              camera_axes: str = "exact", recording_name: str = "the recording", grid_name: str = "the grid",
              **optimize_options) -> Calibration:
    """Geometric extraction (Sec. 3.1) and refinement (Sec. 4.3) of a model from `recording`,
    weighed by `noise` (a NoiseModel, or "survey"), with the residuals of every observation group
    on it and, with `grid` (a second Recording), on that one (Table 5's e_optimized,cross).

    sensors: the sensor terms estimated with the geometry ("identified", "all", "none": the
    paper's rigid model); further keyword arguments go to rtsceres.calibration.optimization.optimize
    (constant=[...], translation_bound=..., encoder_harmonics=..., ...). recording_name /
    grid_name: what the one-line errors call the recordings (their file names in the CLI).
    """
    weights = _noise(noise)
    check_recording(recording, recording_name)
    if grid is not None:
        check_recording(grid, grid_name, sweeps=False, reference=recording, reference_name=recording_name)
    start = time.perf_counter()
    geometric = extract_features(recording, camera_axes=camera_axes).model
    result = optimize(geometric, recording, method=method, noise=weights, sensors=sensors, **optimize_options)
    elapsed = time.perf_counter() - start
    calibration = assess(result.model, recording, grid=grid, recording_name=recording_name, grid_name=grid_name)
    calibration.geometric = geometric
    calibration.result = result
    calibration.noise = weights
    calibration.sensors = sensors
    calibration.time_s = elapsed
    calibration.options = {"method": method, "camera_axes": camera_axes, **optimize_options}
    try:
        calibration.statistics = refinement_statistics(result)
    except (ValueError, TypeError):  # e.g. a free gauge: no variance components
        calibration.statistics = None
    calibration.geometric_residuals = observation_residuals(geometric, recording)
    if grid is not None:
        calibration.geometric_grid_residuals = observation_residuals(geometric, grid)
    return calibration


def assess(model, recording, *, grid=None, recording_name: str = "the recording",
           grid_name: str = "the grid") -> Calibration:
    """The residuals of a given `model` on `recording` (and `grid`), without refining it."""
    check_recording(recording, recording_name, sweeps=False)
    if grid is not None:
        check_recording(grid, grid_name, sweeps=False, reference=recording, reference_name=recording_name)
    for name in GROUPS:
        if name not in model.tools:
            raise ValueError(f"the model has no tool {name!r} (it has {', '.join(model.tools) or 'none'}): judge a "
                             "model of an RTS with an EDM and a camera (rtsceres extract / calibrate make one)")
    return Calibration(model=model, recording=recording, residuals=observation_residuals(model, recording),
                       recording_name=recording_name, grid=grid, grid_name=grid_name if grid is not None else None,
                       grid_residuals=observation_residuals(model, grid) if grid is not None else None)
