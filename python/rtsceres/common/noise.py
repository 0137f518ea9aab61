"""Measurement noise and data defects of a simulated instrument.

`GaussianNoise` (angles, EDM, pixels) or the richer `NoiseModel` (angles in arc seconds or mgon,
EDM a mm + b ppm, pixels, isotropic coordinate noise, the API's output quantisation, gross errors
at a given rate; "survey" = `NoiseModel.survey()`). A simulator (`rtsceres.VirtualRTS`,
`rtsceres.ModelRTS`) perturbs, inside each call, the pointing (phi, theta) by the encoder error,
the EDM distance and the pixel, then the returned points; all from one seeded numpy Generator
(``reset_noise``). ``measure`` aims exactly and reports the controls with the encoder error and
the distance with the EDM error (rounded to the quanta, with gross distance errors).

The same `NoiseModel` describes a real instrument's noise to the refinement
(`rtsceres.position_covariances`, ``optimize(..., noise=...)``): this module holds the
description only, no simulator.
"""

from __future__ import annotations

import dataclasses
from typing import Dict, Optional

from rtsceres.common.validation import is_integer, non_negative
from rtsceres.common.units import RADIANS_PER_UNIT

__all__ = ["GaussianNoise", "NoiseModel"]

# A standard deviation of an angle above this (rad, 5.7 degrees) is not the noise of a surveying
# instrument but, almost surely, arc seconds, mgon or degrees passed as radians.
_MAX_ANGLE_STD = 0.1
# Lengths (m) above this are millimetres passed as metres (std, quantum, gross-error size).
_MAX_LENGTH_NOISE = 1.0


def _noise_number(value, name: str, *, limit: Optional[float] = None, hint: str = "") -> float:
    x = non_negative(value, f"NoiseModel.{name}")
    if limit is not None and x > limit:
        raise ValueError(f"NoiseModel.{name} = {x} is implausibly large (> {limit}){hint}")
    return x


def _one_of(name: str, values: Dict[str, Optional[float]], scale: Dict[str, float], **limits) -> float:
    given = {k: v for k, v in values.items() if v is not None}
    if len(given) > 1:
        raise ValueError(f"NoiseModel: pass only one of {', '.join(given)} (they are the same {name} in other units)")
    if not given:
        return 0.0
    key, value = next(iter(given.items()))
    x = _noise_number(value, key) * scale[key]
    if "limit" in limits and x > limits["limit"]:
        raise ValueError(
            f"NoiseModel.{key} = {value} is {x:.3g} in SI units, implausibly large (> {limits['limit']}): "
            f"{limits.get('hint', '')}"
        )
    return x


_ARCSEC = RADIANS_PER_UNIT["arcsec"]
_MGON = RADIANS_PER_UNIT["mgon"]


@dataclasses.dataclass(frozen=True)
class GaussianNoise:
    """Zero-mean Gaussian measurement noise of a `VirtualRTS` (standard deviations).

    angle:    rad, added to phi and to theta (independently) as the encoder error of the pointing.
              One error pair is drawn per (phi, theta) pair, i.e. over the broadcast shape of
              phi and theta only, and shared by all distances / pixels measured in that call at
              that pointing.
    distance: m, added to the EDM distance d of `measure_edm` (the camera ray length of
              `backproject` is a geometric choice of the caller, not a measurement: no noise).
    pixel:    px, added to u and to v (independently) in `backproject`.
    seed:     seed of the numpy Generator; a driver with this noise reproduces its sequence of
              measurements exactly (`VirtualRTS.reset_noise` restarts it).
    """

    angle: float = 0.0
    distance: float = 0.0
    pixel: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("angle", "distance", "pixel"):
            value = non_negative(getattr(self, name), f"GaussianNoise.{name}", "standard deviation")
            if name == "angle" and value > _MAX_ANGLE_STD:
                raise ValueError(
                    f"GaussianNoise.angle = {value} rad is implausibly large (> {_MAX_ANGLE_STD} rad): arc seconds, "
                    "mgon or degrees passed as radians? convert with rtsceres.common.units.to_radians(x, 'arcsec')"
                )
            if name == "distance" and value > _MAX_LENGTH_NOISE:
                raise ValueError(
                    f"GaussianNoise.distance = {value} m is implausibly large (> {_MAX_LENGTH_NOISE} m): "
                    "millimetres passed as metres?"
                )
            object.__setattr__(self, name, value)
        if not is_integer(self.seed) or self.seed < 0:
            raise ValueError(f"GaussianNoise.seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def is_zero(self) -> bool:
        return self.angle == 0.0 and self.distance == 0.0 and self.pixel == 0.0



class NoiseModel:
    """Measurement noise and data defects of a simulated instrument, from a seeded numpy Generator.

    Keyword-only; every quantity is stored in radians / metres / pixels, and the unit keywords
    convert explicitly (pass at most one spelling of each quantity):

    angle, angle_arcsec, angle_mgon:
        standard deviation of the encoder error added to phi and to theta (independently), one
        pair per pointing (as `GaussianNoise.angle`).
    distance, distance_mm; distance_ppm:
        EDM noise "a + b ppm": the standard deviation of the error added to an EDM distance d is
        a + b 1e-6 |d| (a = distance in m, b = distance_ppm).
    pixel:
        standard deviation (px) of the error added to u and to v of `backproject` and
        `image_points`.
    coordinate, coordinate_mm:
        isotropic Gaussian error (std per coordinate, m) added to every returned point (the noise
        model the least-squares refinement assumes; useful for statistical tests).
    quantum, quantum_mm:
        output quantisation of the API: returned coordinates (and `measure`'s slope distance)
        are rounded to multiples of quantum (e.g. 1e-4 m = 0.1 mm). 0: none.
    camera_quantum, camera_quantum_mm:
        the rounding of the camera's points where it differs from quantum: None (default) rounds
        them like every other coordinate; 0 leaves them in full precision, as camera points
        computed by a driver from the exterior orientation are (`rtsceres record --geocom`).
    angle_quantum, angle_quantum_arcsec, angle_quantum_mgon:
        rounding of the angles `measure` reports (display resolution). 0: none.
    outlier_rate, outlier_size, outlier_size_mm:
        gross errors: each returned point is, with probability outlier_rate, displaced by
        outlier_size (m) in a uniformly random direction (`measure`: the slope distance by
        +-outlier_size).
    seed:
        seed of the numpy Generator; a driver reproduces its measurements exactly from it
        (`reset_noise`).

    Order inside one call: pointing error, distance / pixel error, the instrument's kinematics,
    coordinate error, gross errors, quantisation. A `GaussianNoise` is the special case
    ``NoiseModel(angle=g.angle, distance=g.distance, pixel=g.pixel, seed=g.seed)`` and draws the
    same random numbers (`NoiseModel.coerce`).
    """

    __slots__ = ("angle", "distance", "distance_ppm", "pixel", "coordinate", "quantum", "angle_quantum",
                 "outlier_rate", "outlier_size", "seed", "_camera_quantum")

    def __init__(
        self,
        *,
        angle: Optional[float] = None,
        angle_arcsec: Optional[float] = None,
        angle_mgon: Optional[float] = None,
        distance: Optional[float] = None,
        distance_mm: Optional[float] = None,
        distance_ppm: float = 0.0,
        pixel: float = 0.0,
        coordinate: Optional[float] = None,
        coordinate_mm: Optional[float] = None,
        quantum: Optional[float] = None,
        quantum_mm: Optional[float] = None,
        angle_quantum: Optional[float] = None,
        angle_quantum_arcsec: Optional[float] = None,
        angle_quantum_mgon: Optional[float] = None,
        camera_quantum: Optional[float] = None,
        camera_quantum_mm: Optional[float] = None,
        outlier_rate: float = 0.0,
        outlier_size: Optional[float] = None,
        outlier_size_mm: Optional[float] = None,
        seed: int = 0,
    ):
        angle_hint = "did you pass arc seconds, mgon or degrees as radians? use angle_arcsec= or angle_mgon="
        length_hint = "did you pass millimetres as metres? use the *_mm keyword"
        s = object.__setattr__
        s(self, "angle", _one_of("angle", dict(angle=angle, angle_arcsec=angle_arcsec, angle_mgon=angle_mgon),
                                 dict(angle=1.0, angle_arcsec=_ARCSEC, angle_mgon=_MGON),
                                 limit=_MAX_ANGLE_STD, hint=angle_hint))
        s(self, "distance", _one_of("distance", dict(distance=distance, distance_mm=distance_mm),
                                    dict(distance=1.0, distance_mm=1e-3), limit=_MAX_LENGTH_NOISE, hint=length_hint))
        s(self, "distance_ppm", _noise_number(distance_ppm, "distance_ppm", limit=1e4, hint=" (parts per million)"))
        s(self, "pixel", _noise_number(pixel, "pixel", limit=1e4, hint=" pixels"))
        s(self, "coordinate", _one_of("coordinate", dict(coordinate=coordinate, coordinate_mm=coordinate_mm),
                                      dict(coordinate=1.0, coordinate_mm=1e-3), limit=_MAX_LENGTH_NOISE,
                                      hint=length_hint))
        s(self, "quantum", _one_of("quantum", dict(quantum=quantum, quantum_mm=quantum_mm),
                                   dict(quantum=1.0, quantum_mm=1e-3), limit=_MAX_LENGTH_NOISE, hint=length_hint))
        s(self, "angle_quantum", _one_of(
            "angle_quantum",
            dict(angle_quantum=angle_quantum, angle_quantum_arcsec=angle_quantum_arcsec,
                 angle_quantum_mgon=angle_quantum_mgon),
            dict(angle_quantum=1.0, angle_quantum_arcsec=_ARCSEC, angle_quantum_mgon=_MGON),
            limit=_MAX_ANGLE_STD, hint=angle_hint))
        s(self, "_camera_quantum", None if camera_quantum is None and camera_quantum_mm is None else _one_of(
            "camera_quantum", dict(camera_quantum=camera_quantum, camera_quantum_mm=camera_quantum_mm),
            dict(camera_quantum=1.0, camera_quantum_mm=1e-3), limit=_MAX_LENGTH_NOISE, hint=length_hint))
        rate = _noise_number(outlier_rate, "outlier_rate")
        if rate > 1.0:
            raise ValueError(f"NoiseModel.outlier_rate is a probability in [0, 1], got {rate} (5 % is 0.05)")
        s(self, "outlier_rate", rate)
        s(self, "outlier_size", _one_of("outlier_size", dict(outlier_size=outlier_size, outlier_size_mm=outlier_size_mm),
                                        dict(outlier_size=1.0, outlier_size_mm=1e-3), limit=100.0,
                                        hint=length_hint))
        if rate > 0.0 and self.outlier_size == 0.0:
            raise ValueError("NoiseModel: outlier_rate > 0 needs the size of the gross errors, outlier_size (m) "
                             "or outlier_size_mm")
        if not is_integer(seed) or seed < 0:
            raise ValueError(f"NoiseModel.seed must be a non-negative integer, got {seed!r}")
        s(self, "seed", int(seed))

    def __setattr__(self, name, value):
        raise AttributeError("NoiseModel is immutable; use NoiseModel.replace(...)")

    @property
    def camera_quantum(self) -> float:
        """The rounding of the camera's points (m): camera_quantum if given, else quantum."""
        return self.quantum if self._camera_quantum is None else self._camera_quantum

    def tool_quantum(self, is_camera: bool) -> float:
        """The rounding (m) of a point of the camera (is_camera) or of the EDM."""
        return self.camera_quantum if is_camera else self.quantum

    def _values(self) -> tuple:
        return tuple(getattr(self, k) for k in self.__slots__)

    def __eq__(self, other) -> bool:
        return isinstance(other, NoiseModel) and self._values() == other._values()

    def __hash__(self) -> int:
        return hash(self._values())

    def __repr__(self) -> str:
        parts = []
        if self.angle:
            parts.append(f"angle={self.angle / _ARCSEC:.4g}\"")
        if self.distance or self.distance_ppm:
            parts.append(f"distance={self.distance * 1e3:.4g} mm + {self.distance_ppm:.4g} ppm")
        if self.pixel:
            parts.append(f"pixel={self.pixel:.4g} px")
        if self.coordinate:
            parts.append(f"coordinate={self.coordinate * 1e3:.4g} mm")
        if self.quantum:
            parts.append(f"quantum={self.quantum * 1e3:.4g} mm")
        if self._camera_quantum is not None:
            parts.append(f"camera_quantum={self._camera_quantum * 1e3:.4g} mm")
        if self.angle_quantum:
            parts.append(f"angle_quantum={self.angle_quantum / _ARCSEC:.4g}\"")
        if self.outlier_rate:
            parts.append(f"outliers={self.outlier_rate:.4g} x {self.outlier_size * 1e3:.4g} mm")
        parts.append(f"seed={self.seed}")
        return f"NoiseModel({', '.join(parts)})"

    def replace(self, **changes) -> "NoiseModel":
        """A copy with some quantities changed (SI keywords or the unit spellings)."""
        current = {k.lstrip("_"): getattr(self, k) for k in self.__slots__}
        groups = {
            "camera_quantum": ("camera_quantum_mm",),
            "angle": ("angle_arcsec", "angle_mgon"), "distance": ("distance_mm",),
            "coordinate": ("coordinate_mm",), "quantum": ("quantum_mm",),
            "angle_quantum": ("angle_quantum_arcsec", "angle_quantum_mgon"), "outlier_size": ("outlier_size_mm",),
        }
        for key, spellings in groups.items():
            if any(s in changes for s in spellings):
                current.pop(key)
        current.update(changes)
        return NoiseModel(**current)

    @property
    def is_zero(self) -> bool:
        """True if the model changes nothing (no noise, no quantisation, no outliers)."""
        return self.camera_quantum == 0.0 and all(
            getattr(self, k) == 0.0 for k in self.__slots__ if k not in ("seed", "_camera_quantum"))

    @classmethod
    def survey(cls, seed: int = 0) -> "NoiseModel":
        """The noise of a 1" total station (ISO 17123-3 class): angles 1" (0.31 mgon) per reading,
        EDM 1 mm + 1.5 ppm, target centring in the image 0.1 px, coordinates output at 0.1 mm,
        angles displayed at 0.1"; no gross errors."""
        return cls(angle_arcsec=1.0, distance_mm=1.0, distance_ppm=1.5, pixel=0.1, quantum_mm=0.1,
                   angle_quantum_arcsec=0.1, seed=seed)

    @classmethod
    def coerce(cls, noise) -> Optional["NoiseModel"]:
        """None, a NoiseModel, a GaussianNoise (converted, same random draws) or the name "survey"."""
        if noise is None or isinstance(noise, NoiseModel):
            return noise
        if isinstance(noise, GaussianNoise):
            return cls(angle=noise.angle, distance=noise.distance, pixel=noise.pixel, seed=noise.seed)
        if isinstance(noise, str):
            if noise == "survey":
                return cls.survey()
            raise ValueError(f"unknown noise preset {noise!r}; the only named noise is 'survey'")
        raise ValueError(
            f"noise must be a GaussianNoise, a NoiseModel, 'survey' or None, got {type(noise).__name__}"
        )
