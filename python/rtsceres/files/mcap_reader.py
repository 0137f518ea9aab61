"""Reading an MCAP run back (`rtsceres.files.mcap_writer`): every message decoded with its ROS 2
type, in log-time order.

``read_mcap(path)`` returns `McapMessage` (topic, type, time in s, decoded message) items; the
messages are rosbags' typed objects (fields as in the .msg files; arrays as numpy arrays), for any
MCAP file with ROS 2 (CDR) messages of the standard types, not only the package's own.
"""

from __future__ import annotations

import os
from typing import Dict, List, NamedTuple

from rtsceres.files import ros_messages as ros

__all__ = ["McapMessage", "read_mcap", "by_topic"]


class McapMessage(NamedTuple):
    topic: str
    typename: str
    time: float
    message: object


def read_mcap(path) -> List[McapMessage]:
    try:
        from mcap.reader import make_reader
    except ImportError:
        raise ImportError("reading MCAP needs mcap and rosbags: pip install 'rtsceres[mcap]'") from None
    store = ros.typestore()
    path = os.fspath(path)
    out: List[McapMessage] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                raise ValueError(f"{path}: topic {channel.topic} is not ROS 2 (CDR) data")
            typename = schema.name if "/msg/" in schema.name else schema.name.replace("/", "/msg/", 1)
            if typename not in store.types:
                raise ValueError(f"{path}: topic {channel.topic} has type {schema.name}, not a standard ROS 2 type")
            out.append(McapMessage(channel.topic, typename, message.log_time * 1e-9,
                                   store.deserialize_cdr(message.data, typename)))
    return out


def by_topic(messages) -> Dict[str, List[McapMessage]]:
    """The messages grouped by topic (each group in time order)."""
    groups: Dict[str, List[McapMessage]] = {}
    for m in messages:
        groups.setdefault(m.topic, []).append(m)
    return groups
