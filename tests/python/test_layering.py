"""The package's layering: each sub-package imports only from the layers below it, never from a
sibling of its own layer or from above, and no module imports itself back through others.

Layers (lowest first); a package may import any package of a lower layer:

    0  _core, _version                  the C++ core and the package version
    1  common                           the helpers every layer shares
    2  scene | motion                   the world the sensors see | time, axes and tracking
    3  instrument | calibration         the device API and simulators | protocol, recordings,
                                        extraction, refinement, evaluation (from any instrument)
    4  files                            model files, URDF, DH tables, camera export
    5  reports | geocom | viewer        workflow, figures, report | the GeoCOM server and driver |
                                        the live view and session log (a server's observers)
    6  rtsceres (__init__, _moved)      the public API, built from the sub-packages
    7  cli (and rtsceres.__main__)      the command line, which uses the public API

So, for example: calibration never imports the simulator (instrument), scene geometry never imports
GeoCOM, time or the instrument, files never import reports, nothing below the command line imports
it. Function-level (lazy) imports count like module-level ones: a lazy import is still a
dependency. The graph is read from the source with `ast`, so the test sees every import statement.
"""

import ast
from pathlib import Path

import pytest

import rtsceres

PACKAGE_DIR = Path(rtsceres.__file__).parent

LAYERS = {
    "_core": 0, "_version": 0,
    "common": 1,
    "scene": 2, "motion": 2,
    "instrument": 3, "calibration": 3,
    "files": 4,
    "reports": 5, "geocom": 5, "viewer": 5,
    "": 6,  # the package's own top-level modules: __init__ and _moved
    "cli": 7,
}


def module_name(path: Path) -> str:
    parts = ("rtsceres",) + path.relative_to(PACKAGE_DIR).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    relative = Path(*name.split(".")[1:])
    return (PACKAGE_DIR / relative).with_suffix(".py").exists() or (PACKAGE_DIR / relative / "__init__.py").exists() \
        or (name == "rtsceres._core")


def package_of(name: str) -> str:
    """The layer key of a module name: its first component under rtsceres ('' for top-level modules)."""
    parts = name.split(".")
    if len(parts) == 1:
        return ""
    if parts[1] == "__main__":
        return "cli"  # python -m rtsceres is the command line
    if len(parts) == 2 and parts[1] not in LAYERS:
        return ""  # a top-level module such as rtsceres._moved
    return parts[1]


def imports_of(path: Path):
    """(imported module, line) for every import of an rtsceres module in the file, lazy ones too."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "rtsceres":
                    yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "rtsceres":
            assert node.level == 0, f"{path}:{node.lineno}: use absolute imports"
            for alias in node.names:
                candidate = f"{node.module}.{alias.name}"
                yield (candidate if is_module(candidate) else node.module), node.lineno


MODULES = {module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}
GRAPH = {name: sorted(set(imports_of(path))) for name, path in MODULES.items()}


def test_every_package_has_a_layer():
    packages = {package_of(name) for name in MODULES}
    assert packages <= set(LAYERS), sorted(packages - set(LAYERS))


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_down_the_layers(name):
    own = package_of(name)
    wrong = []
    for imported, line in GRAPH[name]:
        other = package_of(imported)
        if other != own and LAYERS[other] >= LAYERS[own]:
            wrong.append(f"line {line}: {imported} (layer {LAYERS[other]}, {other or 'rtsceres'}) from layer "
                         f"{LAYERS[own]} ({own or 'rtsceres'})")
    assert not wrong, f"{name} imports upward or sideways:\n" + "\n".join(wrong)


def test_modules_import_the_module_that_defines_a_name():
    # Inside the package a name comes from its own module, not through a package's __init__
    # (which imports the whole package): this keeps the module graph below honest and acyclic.
    wrong = []
    for name, path in MODULES.items():
        if package_of(name) == "" and not name.endswith("_core"):
            continue  # the public API is built from the sub-packages' __init__ files
        for imported, line in GRAPH[name]:
            target = MODULES.get(imported)
            if target is not None and target.name == "__init__.py" and imported not in ("rtsceres", "rtsceres.common") \
                    and not (path.name == "__init__.py" and package_of(imported) == package_of(name)):
                wrong.append(f"{name} line {line}: from {imported} import ...")
            if imported == "rtsceres" and package_of(name) != "cli":
                wrong.append(f"{name} line {line}: imports the top-level package")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles():
    # Depth-first search over module -> imported module (package __init__ files left out: their
    # re-exports point down into their own package by construction).
    edges = {name: {m for m, _ in GRAPH[name] if m in MODULES and MODULES[m].name != "__init__.py" and m != name}
             for name in MODULES if MODULES[name].name != "__init__.py"}
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_checks_can_fail(tmp_path):
    # The graph reader sees a lazy import inside a function, and the layer rule flags it.
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from rtsceres.instrument.virtual_rts import VirtualRTS\n")
    found = list(imports_of(probe))
    assert found == [("rtsceres.instrument.virtual_rts", 2)]
    assert LAYERS[package_of(found[0][0])] >= LAYERS["calibration"]  # would be refused in calibration
