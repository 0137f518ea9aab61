"""The demo tells the paper's story on a noisy instrument; its figures read in plain units; the
command line lists and checks its presets and noise.

The story (Sec. 4.1-4.3, Tables 4-5) is checked on the demo's own instrument and noise against
the instrument's noise-free truth: the refinement must beat the geometric extraction by an order
of magnitude, and the geometric extraction from the same instrument without noise must be exact
to round-off.
"""

import numpy as np
import pytest

import rtsceres
from rtsceres.cli.commands import build_parser, main
from rtsceres.instrument.presets import PRESETS
from rtsceres.reports.workflow import NOISY_PIXEL_OFFSET, run_workflow

pytest.importorskip("matplotlib")

from rtsceres.reports.plots import error_heatmap_figure, error_unit  # noqa: E402

# The geometric extraction on noise-free data: exact to round-off (the tests of the extraction
# require 1e-9 m over the control space; measured ~5e-13 m at 1 m).
EXACT = 1e-9
# "By an order of magnitude" (the paper: 5e-4 -> 2e-5 m); measured on the demo's seed 0: 46 times.
IMPROVEMENT = 10.0


@pytest.fixture(scope="module")
def demo_result():
    driver = rtsceres.VirtualRTS.preset("survey", noise=rtsceres.NoiseModel.survey(seed=0))
    return run_workflow(driver, grid_shape=(24, 12))


def test_the_demo_tells_the_papers_story(demo_result):
    r = demo_result
    assert r.pixel_offset == NOISY_PIXEL_OFFSET
    assert r.noise_free.max <= EXACT  # the exact case, one number of its own
    dh = r.table4[("B", "compound", "DH")].mean
    simplified = r.table4[("B", "compound", "simplified")].mean
    full = r.table5["optimized,full"]["compound"].mean
    reduced = r.table5["optimized"]["compound"].mean
    # the noise makes the geometric model inexact, well above round-off, but better than the spherical one
    assert 1e-5 < dh < simplified
    assert full * IMPROVEMENT < dh and reduced < dh
    assert r.optimized_full.iterations > 0 and r.optimized_gls is not None


def test_the_paper_protocol_for_noise_free_instruments():
    r = run_workflow(rtsceres.VirtualRTS.preset("plt300"), grid_shape=(12, 6))
    assert r.pixel_offset == 1.0 and r.table4[("B", "compound", "DH")].max <= EXACT


def colourbar_labels(fig):
    fig.canvas.draw()
    bars = [ax for ax in fig.axes if "error (method" in ax.get_ylabel()]
    assert bars
    out = []
    for ax in bars:
        assert ax.yaxis.get_offset_text().get_text() == ""  # never "1e-13+8.5e-4"
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        values = [float(x) for x in labels]  # plain numbers
        assert len(set(labels)) == len(labels) >= 2, labels
        out.append((ax.get_ylabel(), values))
    return out


def test_colour_bars_read_in_plain_mm_or_um(demo_result):
    import matplotlib.pyplot as plt

    r = demo_result
    truth = r.driver.with_noise(None)
    phi, theta = np.linspace(0, 6, 13), np.linspace(0.2, 2.2, 7)
    models = {"simplified": r.simplified, "DH": r.geometric, "optimised": r.optimized_full.model,
              "exact": rtsceres.extract(rtsceres.record(truth))}
    fig = error_heatmap_figure(models, truth, phi=phi, theta=theta)
    try:
        labels = colourbar_labels(fig)
    finally:
        plt.close(fig)
    units = [label.split("[")[1].rstrip("]") for label, _ in labels]
    assert set(units) <= {"mm", "um"} and "mm" in units and "um" in units
    # the simplified model's EDM error: the survey preset's 2.4 mm EDM constant shows as about 2.4 (mm)
    simplified_edm = labels[0][1]
    assert units[0] == "mm" and 2.0 < max(simplified_edm) < 3.0


def test_a_constant_map_reads_as_its_value():
    """The noise-free simplified camera error is constant to round-off: one colour, a scale from
    zero, and the value in the title instead of ticks that all read the same."""
    import matplotlib.pyplot as plt

    driver = rtsceres.VirtualRTS.preset("plt300")
    simple = rtsceres.simplify(rtsceres.extract(rtsceres.record(driver)))
    fig = error_heatmap_figure({"simplified": simple}, driver, phi=np.linspace(0, 6, 9), theta=np.linspace(0.2, 2, 5))
    try:
        labels = colourbar_labels(fig)
        titles = [ax.get_title() for ax in fig.axes]
    finally:
        plt.close(fig)
    # the value shown is the camera error eq. 92 gives on this grid (its mean, the map being
    # constant), to the digits the title prints
    P, T = np.meshgrid(np.linspace(0, 6, 9), np.linspace(0.2, 2, 5))
    from rtsceres.calibration.evaluation import point_distances

    per_position = point_distances(simple, driver, P.ravel(), T.ravel(), "cam", "B").mean(axis=1)
    assert np.ptp(per_position) < 1e-9 * per_position.mean()  # constant to round-off, as the docstring says
    error = rtsceres.model_error(simple, driver, P, T, "cam", "B")
    title = next(t for t in titles if t.startswith("simplified: camera (constant "))
    shown = title[len("simplified: camera (constant "):]
    assert shown.endswith(" um)"), title
    digits = shown[:-len(" um)")]
    assert float(digits) == pytest.approx(error.mean * 1e6, abs=0.5 * 10.0 ** -len(digits.partition(".")[2])), title
    assert min(labels[1][1]) == 0.0


def test_error_units():
    assert error_unit(2.4e-3) == (1e3, "mm") and error_unit(1e-3) == (1e3, "mm")
    assert error_unit(9.9e-4) == (1e6, "um") and error_unit(1e-13) == (1e6, "um")


# --------------------------------------------------------------------------- command line


def test_preset_lists_every_preset_and_is_checked_at_parse_time(capsys):
    parser = build_parser()
    for command in ("demo", "record", "evaluate", "plot"):
        with pytest.raises(SystemExit):
            parser.parse_args([command, "--help"])
        help_text = capsys.readouterr().out
        for name in PRESETS:
            assert name in help_text
            rtsceres.VirtualRTS.preset(name)  # every listed preset exists
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args([command, "--preset", "plt3000"] + (["m.json"] if command in ("evaluate", "plot") else [])
                              + (["--out", "x.npz"] if command == "record" else []))
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "invalid choice: 'plt3000'" in err and all(f"'{name}'" in err for name in PRESETS)


def test_noise_options(tmp_path, capsys):
    parser = build_parser()
    demo = parser.parse_args(["demo"])
    assert (demo.preset, demo.noise, demo.default_noise) == ("survey", None, "survey")
    record = parser.parse_args(["record", "--out", "x.npz"])
    assert (record.preset, record.default_noise) == ("plt300", "none")
    assert main(["record", "--out", str(tmp_path / "r.npz"), "--noise", "survey", "--noise-angle", "1"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    # --noise survey on record: the same draws as NoiseModel.survey(seed)
    assert main(["record", "--preset", "survey", "--noise", "survey", "--noise-seed", "3",
                 "--out", str(tmp_path / "s.npz")]) == 0
    expected = rtsceres.record(rtsceres.VirtualRTS.preset("survey", noise=rtsceres.NoiseModel.survey(seed=3)))
    got = rtsceres.Recording.load_npz(str(tmp_path / "s.npz"))
    np.testing.assert_array_equal(got.edm_points, expected.edm_points)
