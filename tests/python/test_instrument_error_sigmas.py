"""Standard deviations of the instrument errors in surveying terms (rtsceres.reports.instrument_error_sigmas):
against the solver's own standard deviation where an error is one parameter, and against the
scatter of the errors over independent noisy recordings of one instrument (Monte Carlo)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rtsceres
from rtsceres.instrument.surveying_errors import InstrumentErrors, format_instrument_errors, instrument_errors
from rtsceres.reports.calibration import calibrate
from rtsceres.reports.instrument_error_sigmas import instrument_error_sigmas

#: Central differences of the errors against the solver's analytic Jacobian: steps of ~1e-6
#: relative leave ~1e-6 relative of truncation and round-off.
DIFFERENCE_RTOL = 1e-4
#: Monte Carlo recordings; the sample standard deviation of n Gaussian values has a relative
#: standard error of 1 / sqrt(2 (n - 1)) = 9.2 % for n = 60, so a band of 4 of those (37 %) around
#: the prediction fails a right sigma with probability ~6e-5 per error, and a sigma off by 2x always.
N_RECORDINGS = 60
MC_BAND = 4.0 / math.sqrt(2 * (N_RECORDINGS - 1))
#: Errors compared in the Monte Carlo (angles and lengths with sigmas well above round-off).
MC_FIELDS = ("collimation", "tilt_axis", "vertical_index", "edm_constant", "axis_offset")


def _calibration(seed):
    """A 1" instrument's noise with Gaussian coordinate noise of the 0.1 mm rounding's variance
    (q / sqrt(12)) in place of the rounding: on the nearly aligned survey preset the rounding of a
    coordinate that hardly moves between positions is one bias, the same in every recording, and
    would not scatter over the Monte Carlo as the q^2 / 12 it is weighed with."""
    noise = rtsceres.NoiseModel.survey(seed=seed).replace(quantum=0.0, coordinate=1e-4 / math.sqrt(12.0))
    driver = rtsceres.VirtualRTS.preset("survey", noise=noise)
    return calibrate(rtsceres.record(driver, n_per_joint=15, faces=(1, 2), pixel_offset=400.0), noise=noise,
                     sensors="none")


def test_an_error_that_is_one_parameter_has_that_parameters_sigma():
    cal = _calibration(1)
    sigmas = instrument_error_sigmas(cal.result)
    names = list(cal.result.parameter_names)
    # the tilting-axis offset is the DH length a_1 (the common normal of the two axes)
    solver = cal.result.standard_deviations[names.index("joint1.a")]
    assert sigmas.axis_offset == pytest.approx(solver, rel=DIFFERENCE_RTOL)
    table = format_instrument_errors(instrument_errors(cal.model), sigmas=sigmas)
    assert table.splitlines()[0].endswith(" std |") and f"{sigmas.axis_offset * 1e3:.4f} mm" in table


def test_the_sigmas_predict_the_scatter_over_independent_recordings():
    values = {f: [] for f in MC_FIELDS}
    predicted = {f: [] for f in MC_FIELDS}
    for seed in range(N_RECORDINGS):
        cal = _calibration(100 + seed)
        errors, sigmas = instrument_errors(cal.model), instrument_error_sigmas(cal.result)
        for f in MC_FIELDS:
            values[f].append(getattr(errors, f))
            predicted[f].append(getattr(sigmas, f))
    for f in MC_FIELDS:
        scatter = float(np.std(values[f], ddof=1))
        sigma = float(np.mean(predicted[f]))
        assert abs(scatter / sigma - 1.0) <= MC_BAND, (f, scatter, sigma)


def test_no_sigmas_without_the_instruments_noise():
    driver = rtsceres.VirtualRTS.preset("survey")
    rec = rtsceres.record(driver, n_per_joint=6)
    result = rtsceres.optimize(rtsceres.extract(rec), rec)  # ordinary least squares: no a-priori covariance
    assert instrument_error_sigmas(result) is None
    with pytest.raises(ValueError, match="sigmas must be an InstrumentErrors"):
        format_instrument_errors(InstrumentErrors(), sigmas={"collimation": 1.0})
