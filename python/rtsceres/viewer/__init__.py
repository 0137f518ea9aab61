"""Seeing the simulator: a live 3D view in the browser (`LiveView`, viser) of an instrument, its
scene and its GeoCOM clients' requests. See docs/live-view.md."""

from rtsceres.viewer.live_view import BEAM_LENGTH, DEFAULT_RATE, LiveView
from rtsceres.viewer.state import RequestLog, ViewState

__all__ = ["LiveView", "RequestLog", "ViewState", "DEFAULT_RATE", "BEAM_LENGTH"]
