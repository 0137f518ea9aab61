"""The atmospheric scale correction (ppm) of an EDM distance from ``TMC_SetAtmCorr``'s carrier
wavelength, pressure, dry and wet temperature.

An EDM's distance scale is set for a reference atmosphere; in other air the light travels at
another speed and the instrument corrects by ppm = N_ref - N (N the group refractivity of the
air, (n - 1) 1e6, N_ref the reference atmosphere's). The formulas:

* group refractivity of standard air (0 degC, 1013.25 hPa, dry, 0.0375 % CO2) at carrier
  wavelength lambda (um), the IAG 1999 resolution's (after Ciddor; the successor of Barrell &
  Sears' 1939 formula the IAG adopted in 1963)::

      N_gr = 287.6155 + 4.88660 / lambda^2 + 0.06800 / lambda^4

* the ambient air at pressure p and water-vapour pressure e (hPa), temperature T (K), the IAG
  formula (Kohlrausch)::

      N_L = (273.15 / 1013.25) N_gr p / T - 11.27 e / T

* the water-vapour pressure from the wet-bulb temperature t_w of a ventilated psychrometer
  (Sprung's formula, wet bulb above 0 degC) with Magnus' saturation pressure over water::

      e = E(t_w) - 0.000662 p (t - t_w),   E(t) = 6.1078 * 10^(7.5 t / (237.3 + t))

* the reference atmosphere, Leica's: 1013.25 hPa, 12 degC, 60 % relative humidity
  (e = 0.6 E(12 degC)). For the 658 nm carrier of TPS1200 / TS instruments this gives
  N_ref = 286.34, the constant of the TPS1200 user manual's atmospheric correction
  ΔD1 = 286.34 - [0.29525 p / (1 + αt) - 4.126e-4 h / (1 + αt) 10^x] (α = 1 / 273.15,
  x = 7.5 t / (237.3 + t) + 0.7857, h the relative humidity in %): that formula is this one at
  658 nm with its group coefficient rounded (0.29525 against N_gr / 1013.25 = 0.29535 per hPa,
  0.1 ppm at 1000 hPa) and h 10^x = 100 e (to 0.03 %).
"""

from __future__ import annotations

import math

__all__ = ["atmospheric_ppm", "group_refractivity", "vapour_pressure", "saturation_pressure",
           "REFERENCE_ATMOSPHERE"]

#: Leica's reference atmosphere: pressure (hPa), temperature (degC), relative humidity (%).
REFERENCE_ATMOSPHERE = (1013.25, 12.0, 60.0)
_T0 = 273.15
_P0 = 1013.25
# Sprung's psychrometer constant (1/degC) of a ventilated psychrometer, wet bulb above 0 degC.
_PSYCHROMETER = 0.000662
# Water vapour's term of the IAG formula (K / hPa).
_VAPOUR = 11.27


def saturation_pressure(t: float) -> float:
    """Magnus' saturation water-vapour pressure over water (hPa) at t (degC)."""
    return 6.1078 * 10.0 ** (7.5 * t / (237.3 + t))


def vapour_pressure(pressure: float, dry: float, wet: float) -> float:
    """The water-vapour pressure (hPa) from the dry and wet-bulb temperatures (degC) at
    `pressure` (hPa), Sprung's formula; ValueError for a pair no air has (wet above dry, or so
    far below that the vapour pressure would be negative)."""
    if wet > dry:
        raise ValueError(f"the wet-bulb temperature {wet} degC is above the dry temperature {dry} degC")
    e = saturation_pressure(wet) - _PSYCHROMETER * pressure * (dry - wet)
    if e < 0.0:
        raise ValueError(f"wet-bulb {wet} degC at dry {dry} degC and {pressure} hPa: no air is that dry")
    return e


def group_refractivity(wavelength: float) -> float:
    """N_gr of standard air at carrier `wavelength` (m), the IAG 1999 formula."""
    lam = wavelength * 1e6  # um
    return 287.6155 + 4.88660 / lam ** 2 + 0.06800 / lam ** 4


def _refractivity(n_gr: float, pressure: float, t: float, e: float) -> float:
    T = t + _T0
    return (_T0 / _P0) * n_gr * pressure / T - _VAPOUR * e / T


def atmospheric_ppm(wavelength: float, pressure: float, dry: float, wet: float) -> float:
    """The atmospheric correction (ppm) of a distance measured with carrier `wavelength` (m) in
    air of `pressure` (hPa), dry and wet-bulb temperatures (degC): N_ref - N_L (module docstring);
    0 in the reference atmosphere, positive in thinner or warmer air."""
    n_gr = group_refractivity(wavelength)
    p0, t0, h0 = REFERENCE_ATMOSPHERE
    reference = _refractivity(n_gr, p0, t0, 0.01 * h0 * saturation_pressure(t0))
    return reference - _refractivity(n_gr, pressure, dry, vapour_pressure(pressure, dry, wet))
