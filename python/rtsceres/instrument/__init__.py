"""The instrument: the device and instrument API every simulator shares (`api`: faces,
`Measurement`, `ImagePoints`, the noise pipeline), the virtual instrument (`virtual_rts`) with its
own independent kinematics (`virtual_kinematics`), presets (`presets`) and reading errors
(`sensor_errors`), a simulator on any model (`model_rts`), and the classic instrument errors of a
model in surveying terms (`surveying_errors`).

The refinement never imports this package: calibrating a real instrument needs no simulator.
"""

from rtsceres.instrument.api import AngleReading, ImagePoints, Measurement, TargetHidden, face_of, other_face
from rtsceres.instrument.model_rts import ModelRTS
from rtsceres.instrument.surveying_errors import InstrumentErrors, format_instrument_errors, instrument_errors
from rtsceres.instrument.virtual_kinematics import CameraMount
from rtsceres.instrument.virtual_rts import VirtualRTS

__all__ = ["AngleReading", "CameraMount", "ImagePoints", "InstrumentErrors", "Measurement", "ModelRTS", "TargetHidden",
           "VirtualRTS",
           "face_of", "format_instrument_errors", "instrument_errors", "other_face"]
