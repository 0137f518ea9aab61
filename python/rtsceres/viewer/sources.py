"""Where a live view gets its `ViewState` from: a GeoCOM server's served instrument, or the
poses a Python program sets on any instrument.

`ServedSource` reads a `rtsceres.geocom.instrument.ServedInstrument` by duck typing (this package
sits beside ``geocom`` in the layering and does not import it): its true pointing ``phi``,
``theta``, its clock, lock status, last distance and images. These are the same attributes the
instrument's own RPC modules read; the reads take no lock, so a snapshot never delays a request
(`rtsceres.viewer.state`).

`ManualSource` is for a program that drives an instrument itself (a `rtsceres.VirtualRTS`, a
`rtsceres.ModelRTS` or a bare `rtsceres.KinematicModel`): it follows the instrument's own
``pointing`` and ``time`` (where its motors are, its clock) until the program calls
``view.show(phi, theta, ...)``, from then on what the program shows.
"""

from __future__ import annotations

import math
import threading
from typing import Optional, Tuple

from rtsceres._core import KinematicModel
from rtsceres.instrument.model_rts import ModelRTS
from rtsceres.instrument.virtual_rts import VirtualRTS
from rtsceres.viewer.state import ViewState

__all__ = ["ServedSource", "ManualSource", "model_of"]


def model_of(instrument) -> Tuple[KinematicModel, str, str]:
    """(kinematic model, EDM tool, camera tool) of any instrument the package simulates or serves."""
    if isinstance(instrument, KinematicModel):
        return instrument, "edm", "cam"
    if isinstance(instrument, VirtualRTS):
        return instrument.truth, "edm", "cam"
    if isinstance(instrument, ModelRTS):
        return instrument.model, instrument.edm_tool, instrument.cam_tool
    served = getattr(instrument, "_model", None)
    if isinstance(served, KinematicModel):  # a served instrument
        return served, instrument._edm, instrument._cam
    raise ValueError(f"a live view shows a VirtualRTS, a ModelRTS, a KinematicModel or a served instrument, "
                     f"got {type(instrument).__name__}")


class ServedSource:
    """Snapshots of a served instrument (module docstring)."""

    def __init__(self, served):
        self.served = served
        self.model, self.edm, self.cam = model_of(served)

    def values(self) -> tuple:
        """(phi, theta, clock, lock, distance or None, requests) now, as a plain tuple: the
        cheapest snapshot (the session log takes one per request)."""
        s = self.served
        phi, theta = float(s.phi), float(s.theta)
        motion = s._motion
        try:
            clock = float(motion.time.now)
            lock = int(motion.lock_status())
        except (AttributeError, TypeError, ValueError):  # a state mid-change: the next frame has it
            clock, lock = 0.0, 0
        measured = s._distance
        distance = float(measured[0]) if measured is not None and not measured[2] else None
        return phi, theta, clock, lock, distance, int(s.requests)

    def __call__(self, images: bool = True) -> ViewState:
        """The state now; images=False leaves out the newest image's name (listing the store is
        the one read that costs more than an attribute)."""
        phi, theta, clock, lock, distance, requests = self.values()
        image = None
        if images:
            try:
                files = self.served.images.files()
                image = files[-1].name if files else None
            except (RuntimeError, OSError):  # the store changed while being listed
                pass
        return ViewState(phi, theta, clock, lock, distance, image, requests)

    def image(self, name: str) -> bytes:
        return self.served.images.read(name)


class ManualSource:
    """The pose a program sets with ``show(phi, theta, time=, lock=, distance=)``."""

    def __init__(self, instrument):
        self.instrument = instrument
        self.model, self.edm, self.cam = model_of(instrument)
        self._state = ViewState(0.0, 0.5 * math.pi)
        self._shown = False
        self._images: dict = {}
        self._lock = threading.Lock()

    def show(self, phi: float, theta: float, *, time: float = 0.0, lock: int = 0,
             distance: Optional[float] = None, image_png: Optional[bytes] = None) -> None:
        for name, value in (("phi", phi), ("theta", theta), ("time", time)):
            if not math.isfinite(float(value)):
                raise ValueError(f"{name} must be finite, got {value!r}")
        with self._lock:
            image = self._state.image
            if image_png is not None:
                image = f"image_{len(self._images)}"
                self._images = {image: bytes(image_png)}
            self._state = ViewState(float(phi), float(theta), float(time), int(lock),
                                    None if distance is None else float(distance), image, self._state.requests)
            self._shown = True

    def __call__(self, images: bool = True) -> ViewState:
        """The state now (images: as `ServedSource`; the shown image's name costs nothing here)."""
        if not self._shown and hasattr(self.instrument, "pointing"):
            try:
                phi, theta = self.instrument.pointing
                return ViewState(float(phi), float(theta), float(self.instrument.time))
            except (AttributeError, TypeError, ValueError):  # mid-change: the next frame has it
                return self._state
        return self._state

    def image(self, name: str) -> bytes:
        return self._images[name]
