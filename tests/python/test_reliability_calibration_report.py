"""Atomic writes of the calibration report: ``rtsceres calibrate --overwrite`` killed in the
middle of writing, or on a full disk, leaves the old report directory file for file as it was.

The report (report.md, the model files, the URDF, the figure) is a set of files swapped in
together (`rtsceres.common.atomic_files.atomic_directory`); here the real command runs in a child
whose files cannot grow beyond FILE_SIZE_LIMIT bytes: with SIGXFSZ's default action the kernel
kills it at that byte (no handler, no clean-up, like SIGKILL), with the signal ignored the write
fails with EFBIG as on a full disk.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import sys

import pytest

import rtsceres
from rtsceres.cli.commands import main

from conftest import child_env

#: Far below the size of the report's figure and model files, far above what Python's start needs.
FILE_SIZE_LIMIT = 2048
CHILD_TIMEOUT_S = 120
#: Camera points 400 px apart on a noisy instrument (rtsceres.reports.workflow.NOISY_PIXEL_OFFSET).
PIXEL_OFFSET = 400.0


def _limited():
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT, resource.RLIM_INFINITY))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _calibrate_limited(args, cwd, kill: bool):
    prologue = "import signal; signal.signal(signal.SIGXFSZ, signal.SIG_DFL); " if kill else ""
    code = prologue + "import sys; from rtsceres.cli.commands import main; sys.exit(main(sys.argv[1:]))"
    env = child_env(PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", code, "calibrate", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=CHILD_TIMEOUT_S, preexec_fn=_limited)


def _snapshot(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir()}


@pytest.fixture()
def old_report(tmp_path, capsys):
    driver = rtsceres.VirtualRTS.preset("survey", noise=rtsceres.NoiseModel.survey(seed=5))
    rtsceres.record(driver, n_per_joint=10, pixel_offset=PIXEL_OFFSET).save_csv(tmp_path / "rec.csv")
    out = tmp_path / "report"
    assert main(["calibrate", str(tmp_path / "rec.csv"), "--out", str(out)]) == 0
    capsys.readouterr()
    snapshot = _snapshot(out)
    assert max(len(b) for b in snapshot.values()) > FILE_SIZE_LIMIT  # the limit falls inside the writing
    return out, snapshot


def test_calibrate_killed_while_overwriting_its_report_leaves_the_old_one(tmp_path, old_report):
    out, before = old_report
    done = _calibrate_limited([tmp_path / "rec.csv", "--out", out, "--overwrite"], tmp_path, kill=True)
    assert done.returncode == -signal.SIGXFSZ, (done.returncode, done.stderr)  # really killed midway
    assert _snapshot(out) == before
    # what a kill can leave is hidden beside the report, never in it
    assert all(p.name.startswith(".") for p in tmp_path.iterdir() if p.name not in ("rec.csv", "report"))


def test_calibrate_on_a_full_disk_leaves_the_old_report_and_exits_2(tmp_path, old_report):
    out, before = old_report
    done = _calibrate_limited([tmp_path / "rec.csv", "--out", out, "--overwrite"], tmp_path, kill=False)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.csv", "report"]  # nothing left behind
