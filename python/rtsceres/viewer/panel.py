"""The live view's panel: the angles, the instrument's clock, the lock state, the latest camera
image and the last GeoCOM requests. Text is sent to the page only when it changed."""

from __future__ import annotations

import math
from typing import List, Optional

import numpy as np

from rtsceres.viewer.state import ViewState

__all__ = ["Panel", "LOCK_NAMES", "status_text"]

#: MOT_ReadLockStatus codes as the panel names them.
LOCK_NAMES = {0: "lost / not locked", 1: "locked", 2: "predicting"}
# Size (pixels) of the camera panel's placeholder before the first image.
_PLACEHOLDER = (48, 64)


def status_text(state: ViewState) -> str:
    """The panel's status lines (markdown): pointing in rad and gon, clock, lock, distance."""
    gon = 200.0 / math.pi
    distance = "-" if state.distance is None else f"{state.distance:.4f} m"
    return (f"**Hz (phi)** {state.phi:.6f} rad = {state.phi * gon:.4f} gon  \n"
            f"**V (theta)** {state.theta:.6f} rad = {state.theta * gon:.4f} gon  \n"
            f"**clock** {state.time:.3f} s  \n"
            f"**lock** {LOCK_NAMES.get(state.lock, str(state.lock))}  \n"
            f"**last distance** {distance}  \n"
            f"**requests** {state.requests}")


class Panel:
    """The GUI elements of one view (module docstring)."""

    def __init__(self, gui, title: str):
        gui.add_markdown(f"### {title}")
        self.status = gui.add_markdown("")
        self.image = gui.add_image(np.zeros(_PLACEHOLDER + (3,), dtype=np.uint8), label="camera", format="png")
        self.requests = gui.add_markdown("*no GeoCOM requests yet*")
        self._status = self._requests = None

    def update(self, state: ViewState, requests: List[str]) -> None:
        text = status_text(state)
        if text != self._status:
            self.status.content = self._status = text
        if requests:
            listing = "**last requests**  \n" + "  \n".join(f"`{line}`" for line in requests)
            if listing != self._requests:
                self.requests.content = self._requests = listing

    def show_image(self, image: Optional[np.ndarray]) -> None:
        if image is not None:
            self.image.image = image
