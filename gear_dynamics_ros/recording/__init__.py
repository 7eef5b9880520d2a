"""MCAP recording, reading and recovery (no physics, no ROS graph).

- :mod:`.writer`: :class:`McapRecorder`, serialized messages into MCAP files that
  rosbag2, Foxglove and the mcap readers accept (split, crash-safe chunks, I/O errors
  reported, never raised).
- :mod:`.reader`: :func:`read_messages`, :func:`recover`, :class:`McapRecording`: finalised
  and truncated files.
- :mod:`.schemas`: schema text, RIHS01 type hash and ``offered_qos_profiles`` of ROS 2 types.
"""

from .errors import RecordingError
from .reader import McapRecording, ReadReport, read_messages, recover
from .writer import McapRecorder

__all__ = ["McapRecorder", "McapRecording", "ReadReport", "RecordingError", "read_messages", "recover"]
