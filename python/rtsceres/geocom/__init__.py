"""GeoCOM: serve any rtsceres instrument to GeoCOM clients, and drive GeoCOM instruments.

* `GeoComServer` serves one simulated instrument (`rtsceres.VirtualRTS`, `rtsceres.ModelRTS` or a
  `rtsceres.KinematicModel`) over TCP or a serial pseudo-terminal, speaking Leica's GeoCOM ASCII
  RPC protocol (`rtsceres.geocom.wire`; semantics in `rtsceres.geocom.instrument` and its procedures
  by subsystem, `rtsceres.geocom.rpc_identity`, `rpc_measurement`, `rpc_positioning`, `rpc_camera`).
* `GeoComRTS` drives any GeoCOM instrument (real or served) through geocompy, with the device API
  `rtsceres.record` uses (`rtsceres.geocom.driver`); `record_geocom` records the paper's protocol from
  it into a CSV written as it goes (`rtsceres.geocom.recorder`).
"""

from rtsceres.geocom.codes import ReturnCode
from rtsceres.geocom.driver import GeoComError, GeoComRTS
from rtsceres.geocom.instrument import ServedInstrument
from rtsceres.geocom.recorder import RecordingWriter, protocol_positions, record_geocom
from rtsceres.geocom.server import GeoComServer
from rtsceres.geocom.wire import crc16_arc

__all__ = ["GeoComError", "GeoComRTS", "GeoComServer", "RecordingWriter", "ReturnCode", "ServedInstrument",
           "crc16_arc", "protocol_positions", "record_geocom"]
