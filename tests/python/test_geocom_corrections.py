"""The corrections a client sets, over TCP with geocompy: BAP_SetPrismType sets the type's prism
constant (Leica's table, checked by the distance to a scene prism of that constant), and
TMC_SetAtmCorr the atmospheric ppm, against the TPS1200 user manual's closed form of the
atmospheric correction (computed here, independently of rtsceres.geocom.atmosphere), which
TMC_GetAtmPpm reads and the EDM distances apply."""

import math

import pytest

import rtsceres
from rtsceres.geocom import GeoComServer

pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

D = 40.0
CARRIER = 0.658e-6  # m: the TPS1200 / TS EDM's, for which the manual's formula is written (and
# the instrument's own: geocompy sends floats with 6 decimals, so the wavelength arrives as 1e-6)
# The manual's formula rounds its group coefficient (0.29525 per hPa against 0.29535 of the IAG
# group refractivity at 658 nm / 1013.25 hPa): up to 0.0001 * 1050 hPa / (1 - 10 / 273.15) =
# 0.11 ppm apart over the atmospheres below.
MANUAL_ROUNDING = 0.15  # ppm
# 15 decimals on the wire and the ideal model's kinematics.
EXACT = 1e-9


def manual_ppm(p: float, t: float, t_wet: float) -> float:
    """ΔD1 of the TPS1200 user manual: 286.34 - [0.29525 p / (1 + αt) - 4.126e-4 h / (1 + αt) 10^x],
    α = 1 / 273.15, x = 7.5 t / (237.3 + t) + 0.7857, with the relative humidity h (%) from the
    wet bulb by Sprung's psychrometer formula and Magnus' saturation pressure."""
    def saturation(x):
        return 6.1078 * 10 ** (7.5 * x / (237.3 + x))
    h = 100.0 * (saturation(t_wet) - 0.000662 * p * (t - t_wet)) / saturation(t)
    a = 1.0 + t / 273.15
    x = 7.5 * t / (237.3 + t) + 0.7857
    return 286.34 - (0.29525 * p / a - 4.126e-4 * h / a * 10 ** x)


@pytest.fixture()
def served():
    scene = rtsceres.Scene()
    scene.add_prism("mini", (0.0, D, 0.0), 0.025, constant=0.0175, facing=(0.0, 0.0, 0.0))
    sim = rtsceres.VirtualRTS.preset("ideal", scene=scene)
    with GeoComServer(sim, port=0) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=10) as conn:
            yield GeoCom(conn), server


def _distance(tps):
    assert tps.tmc.do_measurement().error == GeoComCode.OK
    r = tps.tmc.get_simple_measurement()
    assert r.error == GeoComCode.OK
    return r.params[2]


@pytest.mark.parametrize("kind, constant", [("ROUND", 0.0), ("MINI", 0.0175), ("TAPE", 0.0344), ("THREESIXTY", 0.0231),
                                            ("MINI360", 0.0300), ("MINIZERO", 0.0), ("NDSTAPE", 0.0344),
                                            ("GRZ121", 0.0231), ("MPR122", 0.0281)])
def test_a_prism_type_sets_its_leica_constant(served, kind, constant):
    tps, _ = served
    assert tps.bap.set_prism_type(kind).error == GeoComCode.OK
    assert tps.tmc.get_prism_correction().params == pytest.approx(constant, abs=EXACT)
    # the scene's mini prism reads D + (setting - its constant)
    assert _distance(tps) == pytest.approx(D + constant - 0.0175, abs=EXACT)


def test_a_user_prism_type_keeps_the_constant_set_last(served):
    tps, _ = served
    assert tps.tmc.set_prism_correction(0.0123).error == GeoComCode.OK
    assert tps.bap.set_prism_type("USER1").error == GeoComCode.OK
    assert tps.tmc.get_prism_correction().params == pytest.approx(0.0123, abs=EXACT)
    assert tps.bap.set_prism_type("MINI").error == GeoComCode.OK
    assert tps.bap.get_prism_type().params.value == 1
    assert tps.request(17008, [13]).error == GeoComCode.IVPARAM


@pytest.mark.parametrize("p, t, t_wet", [(1013.25, 12.0, 8.3), (950.0, 25.0, 18.0), (800.0, 35.0, 20.0),
                                         (1050.0, 3.0, 0.5), (700.0, 5.0, 1.0)])
def test_tmc_set_atm_corr_derives_the_manuals_ppm_and_the_distances_apply_it(served, p, t, t_wet):
    tps, _ = served
    expected = manual_ppm(p, t, t_wet)
    assert tps.tmc.set_atmospheric_corrections(CARRIER, p, t, t_wet).error == GeoComCode.OK
    ppm = tps.tmc.get_atmospheric_correction_ppm().params
    assert ppm == pytest.approx(expected, abs=MANUAL_ROUNDING)
    assert tps.bap.set_prism_type("MINI").error == GeoComCode.OK
    assert _distance(tps) == pytest.approx(D * (1.0 + 1e-6 * ppm), abs=EXACT)
    assert _distance(tps) == pytest.approx(D * (1.0 + 1e-6 * expected), abs=D * 1e-6 * MANUAL_ROUNDING)
    # TMC_SetAtmPpm sets the ppm itself
    assert tps.tmc.set_atmospheric_correction_ppm(3.0).error == GeoComCode.OK
    assert tps.tmc.get_atmospheric_correction_ppm().params == pytest.approx(3.0, abs=EXACT)


def test_the_reference_atmosphere_is_zero_ppm_and_thinner_air_positive(served):
    tps, _ = served
    # 12 degC at 60 % relative humidity: the wet bulb that gives it, by bisection on the closed form
    lo, hi = 0.0, 12.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        h = 100.0 * (6.1078 * 10 ** (7.5 * mid / (237.3 + mid)) - 0.000662 * 1013.25 * (12.0 - mid)) \
            / (6.1078 * 10 ** (7.5 * 12.0 / 249.3))
        lo, hi = (mid, hi) if h < 60.0 else (lo, mid)
    assert tps.tmc.set_atmospheric_corrections(CARRIER, 1013.25, 12.0, lo).error == GeoComCode.OK
    assert tps.tmc.get_atmospheric_correction_ppm().params == pytest.approx(0.0, abs=1e-6)
    assert tps.tmc.set_atmospheric_corrections(CARRIER, 900.0, 12.0, lo).error == GeoComCode.OK
    assert tps.tmc.get_atmospheric_correction_ppm().params > 30.0   # ~ 0.28 ppm per hPa
    ppm = tps.tmc.get_atmospheric_correction_ppm().params
    # the wavelength is the instrument's: another one sent is not taken, and reads back as its own
    assert tps.tmc.set_atmospheric_corrections(0.85e-6, 900.0, 12.0, lo).error == GeoComCode.OK
    assert tps.tmc.get_atmospheric_correction_ppm().params == ppm
    assert tps.tmc.get_atmospheric_corrections().params[0] == pytest.approx(CARRIER, abs=1e-15)


def test_impossible_air_answers_ivparam_and_keeps_the_setting(served):
    tps, _ = served
    assert tps.tmc.set_atmospheric_corrections(CARRIER, 950.0, 25.0, 18.0).error == GeoComCode.OK
    before = tps.tmc.get_atmospheric_correction_ppm().params
    for wavelength, p, t, t_wet in ((CARRIER, 1013.25, 10.0, 12.0), (CARRIER, 1013.25, 40.0, 1.0),
                                    (CARRIER, -5.0, 12.0, 8.0), (CARRIER, 1013.25, 120.0, 8.0)):
        assert tps.tmc.set_atmospheric_corrections(wavelength, p, t, t_wet).error == GeoComCode.IVPARAM
    assert tps.tmc.get_atmospheric_correction_ppm().params == before
