"""A model shared between Python threads: while one thread computes with it (the C++ core runs
without the GIL), another reassigns its tools. Every computation must give exactly the answer of
the model before or after the assignment: no crash, no spurious error, no mix.

Run in a child process, so that a crash is a failed test rather than a dead test run; the
hammering is bounded in iterations and in time."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from conftest import child_env

CHILD_TIMEOUT_S = 120

CHILD = textwrap.dedent(r'''
    import sys, threading, time
    import numpy as np
    import rtsceres

    ITERATIONS, SECONDS = int(sys.argv[1]), float(sys.argv[2])
    driver = rtsceres.VirtualRTS.preset("plt300")
    rec = rtsceres.record(driver, n_per_joint=5)
    a = rtsceres.extract(rec)
    tools_a = a.tools
    # the other state: every tool moved by 1 mm, plus many extra tools so the map reallocates
    tools_b = {k: v.copy() for k, v in tools_a.items()}
    for v in tools_b.values():
        v[:3, 3] += 1e-3
    tools_b.update({f"extra{i}": tools_a["edm"] for i in range(50)})
    b = a.copy(); b.tools = tools_b
    phi = np.linspace(0, 6, 2000); theta = np.linspace(0.2, 2.8, 2000)
    target = np.array([3.0, 4.0, 1.0])

    def answers(m):
        return {"tool_pose": m.tool_pose("edm", phi, theta), "edm_point": m.edm_point(phi, theta, 2.0),
                "backproject": m.backproject(phi, theta, 100.0, 200.0, 1.0),
                "aim": np.array(m.aim(target)), "project": np.array(m.project(0.3, 1.2, target)[:4]),
                "optimize": rtsceres.optimize(m, rec, max_iterations=3).model.tools["edm"]}

    expected = [answers(a), answers(b)]
    shared = a.copy()
    stop = threading.Event()
    failures = []

    def mutate():
        for i in range(100 * ITERATIONS):
            if stop.is_set():
                return
            shared.tools = tools_b if i % 2 else tools_a

    def compute(name, fn):
        start = time.monotonic()
        for _ in range(ITERATIONS):
            if time.monotonic() - start > SECONDS:
                break
            try:
                got = np.asarray(fn())
            except Exception as exc:  # a spurious error is a failure too
                failures.append(f"{name}: {type(exc).__name__}: {exc}")
                return
            if not any(np.array_equal(got, e[name]) for e in expected):
                failures.append(f"{name}: an answer of neither model")
                return

    calls = {"tool_pose": lambda: shared.tool_pose("edm", phi, theta),
             "edm_point": lambda: shared.edm_point(phi, theta, 2.0),
             "backproject": lambda: shared.backproject(phi, theta, 100.0, 200.0, 1.0),
             "aim": lambda: np.array(shared.aim(target)),
             "project": lambda: np.array(shared.project(0.3, 1.2, target)[:4]),
             "optimize": lambda: rtsceres.optimize(shared, rec, max_iterations=3).model.tools["edm"]}
    threads = [threading.Thread(target=mutate)] + [threading.Thread(target=compute, args=kv) for kv in calls.items()]
    for t in threads: t.start()
    for t in threads[1:]: t.join()
    stop.set(); threads[0].join()
    print("\n".join(failures) or "ok")
    sys.exit(1 if failures else 0)
''')


@pytest.mark.parametrize("iterations, seconds", [(300, 10.0)])
def test_threads_reassigning_tools_while_others_compute(iterations, seconds):
    env = child_env()
    done = subprocess.run([sys.executable, "-c", CHILD, str(iterations), str(seconds)], env=env, capture_output=True,
                          text=True, timeout=CHILD_TIMEOUT_S)
    assert done.returncode == 0, f"exit {done.returncode}: {done.stdout[-2000:]} {done.stderr[-2000:]}"
    assert done.stdout.strip() == "ok"
