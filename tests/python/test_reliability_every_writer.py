"""Every writer of rtsceres, of the API and of the command line, is killed and limited midway,
and leaves the old file whole: one table, WRITERS, that a new writer must join.

For each writer, a child first writes the file once without limit (its full size N), then
overwrites an old file with the file size limited to N / 2 (RLIMIT_FSIZE): once with SIGXFSZ's
default action (the kernel kills the process at that byte: no handler, no cleanup, like a
SIGKILL midway), once with the signal ignored as Python does (the write fails with EFBIG: a full
disk). Either way the target must still hold the old bytes: a kill may leave a hidden
``.NAME.*.tmp`` beside it, an error leaves nothing.

`test_every_writing_function_is_in_the_table` reads the package's source (ast) for the functions
that write files, and the raw writes (``open(..., "w")``, ``savefig``, ``np.save*``, ``tofile``,
``imwrite``, ``Path.write_text/write_bytes``) outside an atomic block: a writer that is not in
the table, or that writes in place, fails it.
"""

from __future__ import annotations

import ast
import json
import os
import re
import resource
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import rtsceres

from conftest import child_env

CHILD_TIMEOUT_S = 240
#: What the child writes over: must differ from every writer's output.
OLD = b"old content\n"
#: Below this size "half the file" is not midway through any real content.
MIN_FILE_SIZE = 64

PACKAGE_DIR = Path(rtsceres.__file__).parent

# Objects the API writers write, built once in the child (the names below are in scope there).
SETUP = r'''
import numpy as np, rtsceres
from rtsceres.motion.tracking import track
from rtsceres.reports import plots
driver = rtsceres.VirtualRTS.preset("plt300")
rec = rtsceres.record(driver, n_per_joint=6)
model = rtsceres.extract(rec)
scene = rtsceres.Scene()
scene.add("prism", ((0.0, 1.0), ((3.0, 4.0, 1.0), (3.5, 4.0, 1.0))))
scene.add_quad("wall", [-5, 6, -3], [10, 0, 0], [0, 0, 6], texture=rtsceres.Checkerboard(8, 6))
driver.scene = scene
stream = track(driver, "prism", 1.0, 20.0)
shot = rtsceres.render(driver.truth, 0.5, 1.4, scene, size=(64, 48))
cloud = rtsceres.scan(driver.truth, *np.meshgrid(np.linspace(0.3, 0.8, 20), np.linspace(1.2, 1.6, 10)), scene)
'''

#: name -> Python statement writing `path` (overwrite=True) with the objects of SETUP, or
#: ("cli", argv) for a command of the command line writing `{out}`. Every function that writes
#: a file must be reached by one of them: `sinks` lists the functions of the package's source
#: each entry exercises (module:qualname), checked against the source below.
WRITERS = {
    "Recording.save_csv": ("rec.save_csv(path, overwrite=True)", ".csv",
                           ["calibration.recording:Recording.save_csv"]),
    "Recording.save_npz": ("rec.save_npz(path, overwrite=True)", ".npz",
                           ["calibration.recording:Recording.save_npz"]),
    "save_model": ("rtsceres.save_model(model, path, overwrite=True)", ".json", ["files.model_io:save_model"]),
    "save_urdf": ("rtsceres.save_urdf(model, path, overwrite=True)", ".urdf", ["files.urdf:save_urdf"]),
    "save_dh_table": ("rtsceres.save_dh_table(model, path, overwrite=True)", ".csv",
                      ["files.dh_export:save_dh_table"]),
    "save_camera_info": ("rtsceres.save_camera_info(driver.camera, path, overwrite=True)", ".yaml",
                         ["files.camera_export:save_camera_info"]),
    "save_scene": ("rtsceres.save_scene(scene, path, overwrite=True)", ".json", ["scene.scene_file:save_scene"]),
    "RenderResult.save_png": ("shot.save_png(path, overwrite=True)", ".png",
                              ["scene.rendering:RenderResult.save_png", "scene.png:write_png"]),
    "ScanResult.save_ply": ("cloud.save_ply(path, overwrite=True)", ".ply", ["scene.scanning:ScanResult.save_ply"]),
    "TrackingStream.save .npz": ("stream.save(path, overwrite=True)", ".npz", ["motion.tracking:TrackingStream.save"]),
    "TrackingStream.save .csv": ("stream.save(path, overwrite=True)", ".csv", ["motion.tracking:TrackingStream.save"]),
    "plot_error_heatmaps": ("plots.plot_error_heatmaps({'m': model}, driver, path, overwrite=True, "
                            "phi=np.linspace(0, 6, 5), theta=np.linspace(0.5, 2.5, 4))", ".png",
                            ["reports.plots:plot_error_heatmaps"]),
    "plot_residual_history": ("plots.plot_residual_history({'a': [3.0, 2.0, 1.0]}, path, overwrite=True)", ".png",
                              ["reports.plots:plot_residual_history"]),
    "plot_model_frames": ("plots.plot_model_frames(model, path, overwrite=True)", ".png",
                          ["reports.plots:plot_model_frames"]),
    "plot_tracking": ("plots.plot_tracking(stream, path, overwrite=True)", ".png", ["reports.plots:plot_tracking"]),
    # MCAP runs: every one goes through McapWriter (atomic_open); the session log of a server too
    "tracking_to_mcap": ("from rtsceres.files.mcap_runs import tracking_to_mcap\n"
                         "tracking_to_mcap(stream, path, model=model, overwrite=True)", ".mcap",
                         ["files.mcap_writer:McapWriter.__init__"]),
    "recording_to_mcap": ("from rtsceres.files.mcap_runs import recording_to_mcap\n"
                          "recording_to_mcap(rec, path, model=model, overwrite=True)", ".mcap",
                          ["files.mcap_writer:McapWriter.__init__"]),
    "scan_to_mcap": ("from rtsceres.files.mcap_runs import scan_to_mcap\nscan_to_mcap(cloud, path, overwrite=True)",
                     ".mcap", ["files.mcap_writer:McapWriter.__init__"]),
    # the command line: each command that writes a file
    "cli record": (("cli", ["record", "--n-per-joint", "6", "--out", "{out}", "--overwrite"]), ".csv",
                   ["cli.commands:_record", "cli.commands:_save_recording"]),
    "cli extract": (("cli", ["extract", "{dir}/rec.csv", "--out", "{out}", "--overwrite"]), ".json",
                    ["cli.commands:_extract"]),
    "cli optimize": (("cli", ["optimize", "{dir}/model.json", "{dir}/rec.csv", "--out", "{out}", "--overwrite"]),
                     ".json", ["cli.commands:_optimize"]),
    "cli export --urdf": (("cli", ["export", "{dir}/model.json", "--urdf", "{out}", "--overwrite"]), ".urdf",
                          ["cli.commands:_export"]),
    "cli export --dh": (("cli", ["export", "{dir}/model.json", "--dh", "{out}", "--overwrite"]), ".csv", []),
    "cli plot": (("cli", ["plot", "{dir}/model.json", "--out", "{out}", "--overwrite"]), ".png",
                 ["cli.commands:_plot"]),
    "cli render": (("cli", ["render", "--scene", "{dir}/scene.json", "--phi", "0.5", "--theta", "1.4",
                            "--samples", "1", "--out", "{out}", "--overwrite"]), ".png", ["cli.imaging:_render"]),
    "cli scan": (("cli", ["scan", "--scene", "{dir}/scene.json", "--phi", "0.3", "0.8", "--theta", "1.2", "1.6",
                          "--steps", "20", "10", "--out", "{out}", "--overwrite"]), ".ply", ["cli.imaging:_scan"]),
}

#: The demo's report is a set of files swapped in together (`atomic_directory`), tested as a whole
#: in test_reliability_atomic_writes.py (a failure midway, a full disk); GeoCOM's writers belong to
#: the GeoCOM server and its recorder and are listed in docs/reliability.md.
COVERED_ELSEWHERE = {
    "reports.report:": "test_reliability_atomic_writes.py::test_a_full_disk_during_the_demo_*",
    "cli.commands:_demo": "test_reliability_atomic_writes.py::test_a_full_disk_during_the_demo_*",
    "geocom.rpc_camera:": "the GeoCOM camera service (geocom/), write_png: covered by RenderResult.save_png",
    "geocom.recorder:": "test_reliability_recorder.py: the journal kept whole on a kill, --overwrite renamed in when complete",
    "geocom.image_store:": "the GeoCOM server's image store: atomic_open per image (docs/reliability.md)",
    "cli.geocom:_serve": "serve --camera-out writes through save_camera_info, an entry of WRITERS",
    # The calibration report is, like the demo's, a set of files swapped in together by
    # atomic_directory; rtsceres calibrate is killed and limited while writing it on its own.
    "reports.calibration_report:write_calibration_report":
        "test_reliability_calibration_report.py::test_calibrate_*",
    "reports.plots:plot_residual_maps": "save_figure (atomic_files), called inside the report's atomic_directory",
    "cli.calibrate:": "test_reliability_calibration_report.py::test_calibrate_* (write_calibration_report)",
}

# One child runs every writer, each in a process of its own forked from it (cheap: the imports
# and SETUP are done once): a probe run without limit gives the file's size N, then one run per
# mode with the size limited to N / 2. The command-line runs come first, before SETUP, so that no
# forked process inherits the ray caster's state.
RUNNER = textwrap.dedent(r"""
    import json, os, resource, signal, sys, time
    SETUP, folder, timeout = sys.argv[1], sys.argv[2], float(sys.argv[3])
    entries = json.loads(sys.stdin.read())
    from rtsceres.cli.commands import main
    import matplotlib.pyplot  # once, not in every forked run

    def forked(fn, mode, limit, log):
        sys.stdout.flush()
        pid = os.fork()
        if pid == 0:
            try:
                fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
                os.dup2(fd, 2)
                os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
                if mode == "kill":
                    signal.signal(signal.SIGXFSZ, signal.SIG_DFL)
                if limit:
                    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
                code = fn()
            except OSError as exc:
                print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
                code = 3
            except BaseException as exc:
                print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
                code = 4
            sys.stderr.flush()
            os._exit(code or 0)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
            time.sleep(0.01)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        return "timeout"

    def run(entry):
        name, statement, directory = entry["name"], entry["statement"], entry["directory"]
        target = os.path.join(directory, entry["target"])
        probe = os.path.join(folder, "probe-" + entry["key"] + os.path.splitext(target)[1])
        if entry["cli"]:
            call = lambda path: (lambda: main([path if a == target else a for a in statement]))
        else:
            call = lambda path: (lambda: exec(statement, dict(globals(), path=path)))
        status = forked(call(probe), "probe", 0, probe + ".log")
        size = os.path.getsize(probe) if os.path.exists(probe) else 0
        result = {"name": name, "probe": status, "size": size, "start": time.monotonic()}
        for mode in ("kill", "efbig"):
            run_dir = os.path.join(directory, mode)
            with open(os.path.join(run_dir, entry["target"]), "wb") as f:
                f.write(entry["old"].encode())
            here = os.path.join(run_dir, entry["target"])
            result[mode] = forked(call(here) if not entry["cli"] else
                                  (lambda: main([here if a == target else a for a in statement])),
                                  mode, max(size // 2, 1), os.path.join(folder, entry["key"] + "-" + mode + ".log"))
        result["seconds"] = time.monotonic() - result.pop("start")
        print(json.dumps(result), flush=True)

    for entry in entries:
        if entry["cli"]:
            run(entry)
    exec(SETUP)
    for entry in entries:
        if not entry["cli"]:
            run(entry)
""")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The files the command-line writers read: a recording, a model, a scene file."""
    folder = tmp_path_factory.mktemp("inputs")
    driver = rtsceres.VirtualRTS.preset("plt300")
    rec = rtsceres.record(driver, n_per_joint=6)
    rec.save_csv(folder / "rec.csv")
    model = rtsceres.extract(rec)
    # many long tool names: the URDF and DH table are a few kB, written in several pieces
    model.tools = {**model.tools, **{f"tool_{k:03d}_" + "x" * 40: model.tools["edm"] for k in range(40)}}
    rtsceres.save_model(model, folder / "model.json")
    scene = rtsceres.Scene()
    scene.add_quad("wall", [-5, 6, -3], [10, 0, 0], [0, 0, 6], texture=rtsceres.Checkerboard(8, 6))
    rtsceres.save_scene(scene, folder / "scene.json")
    return folder


def _limits():
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


@pytest.fixture(scope="module")
def runs(tmp_path_factory, inputs):
    """{writer name: (its result, its directory)} of one child running every writer."""
    folder = tmp_path_factory.mktemp("writers")
    entries = []
    for k, (name, (statement, suffix, _)) in enumerate(WRITERS.items()):
        directory = folder / f"w{k:02d}"
        for mode in ("kill", "efbig"):
            (directory / mode).mkdir(parents=True)
        target = "target" + suffix
        cli = isinstance(statement, tuple)
        if cli:
            statement = [a.format(out=str(directory / target), dir=str(inputs)) for a in statement[1]]
        entries.append({"name": name, "key": f"w{k:02d}", "statement": statement, "cli": cli,
                        "directory": str(directory), "target": target, "old": OLD.decode()})
    env = child_env(PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-c", RUNNER, SETUP, str(folder), str(CHILD_TIMEOUT_S / 4)],
                          input=json.dumps(entries), cwd=folder, env=env, capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT_S * 4, preexec_fn=_limits)
    results = {r["name"]: r for r in map(json.loads, (x for x in done.stdout.splitlines() if x.startswith("{")))}
    print({k: round(r["seconds"], 1) for k, r in results.items()})
    assert done.returncode == 0, done.stderr[-3000:]
    return {e["name"]: (results.get(e["name"]), Path(e["directory"]), folder / e["key"]) for e in entries}


@pytest.mark.parametrize("name", list(WRITERS))
def test_a_writer_killed_or_limited_midway_leaves_the_old_file(name, runs):
    result, directory, log = runs[name]
    assert result is not None, "the writer did not run"
    assert result["probe"] == 0 and result["size"] >= MIN_FILE_SIZE, \
        (result, Path(f"{directory.parent}/probe-{log.name}{WRITERS[name][1]}.log").read_text()[-2000:])
    target = "target" + WRITERS[name][1]
    kill_log, efbig_log = (Path(f"{log}-{m}.log").read_text() for m in ("kill", "efbig"))
    # killed by the kernel at the limit, midway through the file
    assert result["kill"] == -signal.SIGXFSZ, (result, kill_log[-2000:])
    # a full disk: the API raises OSError (EFBIG); the command line says so in one line and exits 2
    assert result["efbig"] == (2 if isinstance(WRITERS[name][0], tuple) else 3), (result, efbig_log[-2000:])
    if result["efbig"] == 2:
        assert efbig_log.count("\n") == 1 and "rtsceres: error:" in efbig_log, efbig_log
    for mode in ("kill", "efbig"):
        run_dir = directory / mode
        assert (run_dir / target).read_bytes() == OLD, mode
        leftovers = sorted(p.name for p in run_dir.iterdir() if p.name != target)
        if mode == "kill":
            assert all(n.startswith("." + target) and n.endswith(".tmp") for n in leftovers), leftovers
        else:
            assert leftovers == [], leftovers


# --------------------------------------------------------------------------- the table is complete

#: Calls that put a file in place atomically: `rtsceres.common.atomic_files` and the package's
#: thin wrappers of it (whose callers are the writers).
ATOMIC_CALLS = {"atomic_open", "write_text", "write_bytes", "save_figure", "atomic_directory"}
WRAPPERS = {"_write_text", "_open_for_writing"}
#: Calls that write a file by themselves: allowed only on the file object of an atomic block.
RAW_CALLS = {"savefig", "save", "savez", "savez_compressed", "savetxt", "tofile", "imwrite", "write_text",
             "write_bytes"}
#: The names through which a writer is found in its callers (others, like a command's `_plot`,
#: are leaves: the dispatcher that calls them writes nothing itself).
WRITER_NAME = re.compile(r"^_?(save|write|plot_)")
#: Modules whose raw writes are another component's (listed in docs/reliability.md as they are).
RAW_WRITES_ELSEWHERE = {"common.atomic_files", "geocom.recorder"}


def _called_name(call: ast.Call):
    f = call.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def _is_atomic(call: ast.Call, names) -> bool:
    """A call of one of `names`, where write_text/write_bytes are atomic_files' (a bare name or
    ``atomic_files.X``), not pathlib's methods."""
    name = _called_name(call)
    if name not in names:
        return False
    if name in ("write_text", "write_bytes") and isinstance(call.func, ast.Attribute):
        return isinstance(call.func.value, ast.Name) and call.func.value.id == "atomic_files"
    return True


def _functions(tree):
    """(qualname, node) of every function, methods as Class.method (nested functions count as
    part of their enclosing function)."""
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append((prefix + child.name, child))
    visit(tree, "")
    return out


def _modules():
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        yield ".".join(path.relative_to(PACKAGE_DIR).with_suffix("").parts), ast.parse(path.read_text("utf-8"))


def _raw_writes(module, tree):
    """Writes outside an atomic block: open() in a writing mode, and savefig / np.save* /
    tofile / imwrite / pathlib writes whose target is not an atomic block's file object."""
    handles = {item.optional_vars.id for w in ast.walk(tree) if isinstance(w, ast.With) for item in w.items
               if isinstance(item.context_expr, ast.Call) and _is_atomic(item.context_expr, ATOMIC_CALLS | WRAPPERS)
               and isinstance(item.optional_vars, ast.Name)}
    raw = []
    for c in ast.walk(tree):
        if not isinstance(c, ast.Call):
            continue
        name = _called_name(c)
        if name == "open" and isinstance(c.func, ast.Name):
            mode = c.args[1] if len(c.args) > 1 else next((k.value for k in c.keywords if k.arg == "mode"), None)
            if mode is None or (isinstance(mode, ast.Constant) and not set(str(mode.value)) & set("wax+")):
                continue  # reading
            raw.append(f"{module}:{c.lineno} open(mode={ast.unparse(mode)})")
        elif name in RAW_CALLS and isinstance(c.func, ast.Attribute) and not _is_atomic(c, ATOMIC_CALLS):
            first = c.args[0] if c.args else None
            if name in ("write_text", "write_bytes", "tofile") or not (isinstance(first, ast.Name)
                                                                      and first.id in handles):
                raw.append(f"{module}:{c.lineno} {ast.unparse(c)[:60]}")
    return raw


def _source_writers():
    """The functions that write files ({module:qualname}): those calling an atomic writer, and
    (to a fixed point) those calling one of those by name; plus the raw writes of the package."""
    modules = [(m, t, _functions(t)) for m, t in _modules() if m != "common.atomic_files"]
    sinks, raw = set(), []
    for module, tree, functions in modules:
        for qualname, node in functions:
            if qualname not in WRAPPERS and any(isinstance(c, ast.Call) and _is_atomic(c, ATOMIC_CALLS | WRAPPERS)
                                                for c in ast.walk(node)):
                sinks.add(f"{module}:{qualname}")
        if module not in RAW_WRITES_ELSEWHERE:
            raw += _raw_writes(module, tree)
    while True:
        names = {n for n in (s.split(":")[1].rsplit(".", 1)[-1] for s in sinks) if WRITER_NAME.match(n)}
        more = {f"{module}:{qualname}" for module, _, functions in modules for qualname, node in functions
                if any(isinstance(c, ast.Call) and _called_name(c) in names for c in ast.walk(node))} - sinks
        if not more:
            return sinks, raw
        sinks |= more


def test_every_writing_function_is_in_the_table():
    sinks, raw = _source_writers()
    assert raw == [], "files written in place (use rtsceres.common.atomic_files): " + "; ".join(raw)
    tested = {s for _, _, entry_sinks in WRITERS.values() for s in entry_sinks}
    untested = sorted(s for s in sinks - tested if not any(s.startswith(k) for k in COVERED_ELSEWHERE))
    assert untested == [], f"writers missing from WRITERS: {untested}"
    stale = sorted(tested - sinks)
    assert stale == [], f"WRITERS names functions that no longer write: {stale}"
