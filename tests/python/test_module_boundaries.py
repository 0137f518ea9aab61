"""The refinement path (extraction, optimisation, measurement covariances, model files) must not
load the simulator: refining a model of a real instrument needs none of it."""

import subprocess
import sys
from pathlib import Path

import rtsceres

PACKAGE_DIR = Path(rtsceres.__file__).parent

# The modules that simulate an instrument.
SIMULATOR = ("rtsceres.virtual_rts", "rtsceres.virtual_kinematics", "rtsceres.virtual_presets",
             "rtsceres.model_rts", "rtsceres.instrument")
REFINEMENT = ("rtsceres.extraction", "rtsceres.optimization", "rtsceres.measurement_covariance",
              "rtsceres.model_io")

# Runs in a fresh interpreter: the package is registered without executing its __init__ (which
# imports everything for the user's convenience), so only what the imported modules themselves
# import gets loaded. Prints the rtsceres modules loaded after the refinement modules, then after
# a simulator too (the control: the probe does see the simulator when it is imported).
PROBE = """
import importlib, sys, types
package = types.ModuleType("rtsceres")
package.__path__ = [{path!r}]
sys.modules["rtsceres"] = package
def loaded():
    print(" ".join(sorted(m for m in sys.modules if m.startswith("rtsceres."))))
for name in {refinement!r}:
    importlib.import_module(name)
loaded()
importlib.import_module("rtsceres.virtual_rts")
importlib.import_module("rtsceres.model_rts")
loaded()
"""


def test_the_refinement_path_does_not_load_the_simulator():
    code = PROBE.format(path=str(PACKAGE_DIR), refinement=REFINEMENT)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    refinement, with_simulator = (set(line.split()) for line in out.stdout.splitlines())
    assert set(REFINEMENT) <= refinement
    assert not refinement & set(SIMULATOR), sorted(refinement & set(SIMULATOR))
    assert set(SIMULATOR) <= with_simulator  # the check above can fail


def test_no_module_is_shadowed_by_a_package_attribute():
    # rtsceres.<name> must be the module python/rtsceres/<name>.py itself, not a function of the
    # same name that hides it (help(rtsceres.<name>) and `import rtsceres.<name>` would disagree)
    import importlib
    import types

    for path in sorted(PACKAGE_DIR.glob("*.py")):
        name = path.stem
        if name.startswith("_"):
            continue
        importlib.import_module(f"rtsceres.{name}")
        attribute = getattr(rtsceres, name)
        assert isinstance(attribute, types.ModuleType), f"rtsceres.{name} is a {type(attribute).__name__}"
