"""The live view benchmark's paired cost (benchmarks/bench_geocom.py): per-repeat ratios of two
servers' rates, their median, quartiles and mean, against values worked out by hand."""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
from bench_geocom import paired_cost  # noqa: E402

#: Ratios of exact binary fractions and their percentiles: a few ulps.
ROUND_OFF = 1e-12


def test_a_slow_stretch_that_slows_both_runs_of_a_pair_drops_out_of_its_cost():
    plain = [1000.0, 1000.0, 400.0, 1000.0]     # repeat 2: the machine busy, both runs slow
    other = [900.0, 900.0, 360.0, 900.0]        # the served view costs 10 % in every pair
    median, lo, hi, mean = paired_cost(plain, other)
    assert median == pytest.approx(0.1, abs=ROUND_OFF)
    assert lo == pytest.approx(0.1, abs=ROUND_OFF) and hi == pytest.approx(0.1, abs=ROUND_OFF)
    assert mean == pytest.approx(0.1, abs=ROUND_OFF)
    other_mixed = [900.0, 900.0, 900.0, 900.0]  # a pair that ran while only the plain run was slow
    median, lo, hi, mean = paired_cost(plain, other_mixed)
    # costs 0.1, 0.1, -1.25, 0.1: the median keeps 0.1, the quartiles show the outlier's side
    assert median == pytest.approx(0.1, abs=ROUND_OFF)
    assert lo == pytest.approx(np.percentile([0.1, 0.1, -1.25, 0.1], 25), abs=ROUND_OFF) and lo < 0.1
    assert hi == pytest.approx(0.1, abs=ROUND_OFF)
    assert mean == pytest.approx((0.3 - 1.25) / 4, abs=ROUND_OFF)
