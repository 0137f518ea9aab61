"""The snippet of docs/geocom.md "Images and reflectorless distances over the wire" runs as
written: the reflectorless distance is the wall's (a closed form: the plane y = 10 on the
horizontal line of sight), and the downloaded image is a PNG OpenCV reads at the camera's size."""

import pathlib
import re

import numpy as np
import pytest

pytest.importorskip("geocompy")
cv2 = pytest.importorskip("cv2")

DOCS = pathlib.Path(__file__).resolve().parents[2] / "docs"
#: The survey preset's reflectorless EDM (2 x (1 mm + 1.5 ppm)) at 10 m, five sigma, plus its
#: 0.1 mm quantum and the cosine of a V of 1.5708 against pi / 2 (3.7e-6 rad: nothing at 10 m).
WALL_TOLERANCE = 5 * 2 * (1e-3 + 1.5e-5) + 1e-4


def test_images_and_reflectorless_snippet_runs(capsys, tmp_path, monkeypatch):
    text = (DOCS / "geocom.md").read_text()
    start = text.index("## Images and reflectorless distances over the wire\n")
    end = text.find("\n## ", start + 3)
    (code,) = re.findall(r"```python\n(.*?)```", text[start:end], re.S)
    # the README's GeoCOM section shows the same snippet
    readme = (DOCS.parent / "README.md").read_text()
    section = readme[readme.index("## GeoCOM\n"):readme.index("\n## ", readme.index("## GeoCOM\n") + 3)]
    assert re.findall(r"```python\n(.*?)```", section, re.S) == [code]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/geocom.md", "exec"), {})
    d, size = re.fullmatch(r"wall at (\S+) m, image of (\d+) bytes\n", capsys.readouterr().out).groups()
    assert abs(float(d) - 10.0) < WALL_TOLERANCE
    image = cv2.imread(str(tmp_path / "wall_1.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (960, 1280) and (tmp_path / "wall_1.png").stat().st_size == int(size)
    assert np.ptp(image) > 200   # the checkerboard: dark and light squares
