"""McapRecorder: serialized ROS 2 messages into MCAP files that rosbag2, Foxglove and mcap readers accept.

The files follow the ``ros2`` profile: schema ``pkg/msg/Type`` with encoding ``ros2msg``
and the rosbag2-style full definition text, message encoding ``cdr``, channel metadata
``offered_qos_profiles`` (when the QoS is given) and ``topic_type_hash``; chunked
(zstd, lz4 or uncompressed) with message indexes, and the summary the mcap library writes
by default (schemas, channels, Statistics, chunk indexes, summary offsets, CRCs).

Why not ``mcap.writer.Writer``: it closes a chunk by size only (a quiet topic would leave its
messages in memory, and lost to a crash, for as long as the chunk takes to fill), buffers the
file in user space and writes a chunk and its indexes in several calls (a crash or a full disk
can leave half a chunk with no way to know where the good data ends), cannot cut a failed write
back to the last whole chunk and go on, and writes one file (no splitting by size or time, no
latched copies at the start of each file, no lock against recovery). Those are what a recorder
that must survive SIGKILL and a full disk needs; everything else (the records) is the library's.

Schemas, channels, indexes and the summary are built with ``mcap.records``; messages and
chunks are laid out here (the MCAP specification's layout: a chunk keeps the received
CDR bytes as they are, so nothing is copied into a growing buffer). The file layer is this
module's own so that the state only changes once bytes are on disk:

- every completed chunk, with its message indexes, is written straight to the file
  (``os.writev``, no user-space buffer; a chunk of more than 1024 pieces takes several
  calls, and a torn tail is what the reader skips), so after a SIGKILL everything up to
  the last complete chunk is in the file, and
  :func:`gear_dynamics_ros.recording.reader.read_messages` reads it. A chunk is completed
  when it holds ``chunk_size`` bytes (uncompressed) or spans ``chunk_duration_s`` of log
  time, and on :meth:`McapRecorder.flush`;
- a write that fails (disk full, file too large, I/O error) is cut back to the end of the
  last complete chunk, and the file is finished there if the summary still fits, else left
  as a truncated but readable file. Nothing raises to the caller: ``last_error`` says what
  happened, ``healthy`` turns False, further messages are counted as dropped, and
  :meth:`McapRecorder.retry` starts a new file when the caller wants to try again.

Splitting: before a message is written, a new file is started if the current one has
reached ``split_size_bytes`` (bytes on disk plus the open chunk, at the file's compression
ratio so far) or its first message is ``split_duration_s`` or more older, by log time, than
this one. Every file repeats all schemas and channels; no message is lost or repeated at
a boundary. Files are ``<directory>/<prefix>_<YYYY_MM_DD-HH_MM_SS>_<n>.mcap`` (n from 0;
an existing file is never overwritten).

Every file stands alone: a latched topic (added with a transient-local QoS, or
``latched=True``) has its last message remembered, and a file that was started after it
(a split, a retry, or :meth:`McapRecorder.hold_latched` state) begins with a copy of it,
written just before the file's first message. A copy keeps the original's sequence
number and publish time; its log time is that first message's (see ``_write_copies``).
The copies of a file are named in its ``gear_dynamics_ros.latched_copies`` Metadata
record (topic -> sequence number); Statistics count them (they are in the file),
``messages_written`` does not (they are not messages received), and
:func:`..reader.read_messages` can leave them out (``latched_copies=False``) where files
of one recording are read one after another.

While a file is open the recorder holds an exclusive advisory lock on it (``flock``), so
that :func:`..reader.recover_unfinished` never touches another recorder's open file. A
file that fails before any message of its own reached the disk is removed (it would only
be an empty file eating the space that is left), and :meth:`McapRecorder.retry` starts no
file while the file system has less free space than a chunk and the summary need.
"""

from __future__ import annotations

import errno
import fcntl
import os
import struct
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .errors import RecordingError
from .schemas import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    message_definition,
    offered_qos_profiles,
    split_type_name,
    type_hash,
)

PROFILE = "ros2"
MAGIC = b"\x89MCAP0\r\n"
COMPRESSIONS = ("zstd", "lz4", "none")
try:
    from mcap import __version__ as _MCAP_VERSION
except ImportError:  # pragma: no cover
    _MCAP_VERSION = "unknown"
LIBRARY = f"gear_dynamics_ros McapRecorder (mcap-python {_MCAP_VERSION} records)"
#: the Metadata record naming a file's copies of latched messages: topic -> sequence number of the copy
LATCHED_COPIES = "gear_dynamics_ros.latched_copies"
#: the Metadata record rosbag2's MCAP storage writes and reads back (``ros2 bag info`` shows it)
ROSBAG2_METADATA = "rosbag2"
#: rosbag2_storage's BagMetadata version in Jazzy (bag_metadata.hpp); 9 writes QoS policies by name
ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
#: bytes the summary of a file needs beyond its schemas and channels (statistics, indexes, footer), roughly
_SUMMARY_RESERVE = 4096


def normalise_topic(topic: str) -> str:
    """The topic with a leading '/' (pass fully qualified names, e.g. ``subscription.topic_name``)."""
    if not isinstance(topic, str) or not topic.strip("/"):
        raise ValueError(f"topic {topic!r}: expected a ROS topic name such as '/mesh_displacement'")
    return topic if topic.startswith("/") else "/" + topic


#: zstd level 1: on these streams of doubles level 3 saves about 1 % more bytes for about twice the CPU
ZSTD_LEVEL = 1
_zstd_compressors: dict[int, object] = {}


def _zstd_compressor() -> Any:
    """This thread's ZstdCompressor (they are not shared across threads)."""
    import zstandard

    key = threading.get_ident()
    comp = _zstd_compressors.get(key)
    if comp is None:
        comp = _zstd_compressors[key] = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
    return comp


def _compress(kind: str, data: bytes) -> bytes:
    if kind == "zstd":
        return _zstd_compressor().compress(data)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.compress(data)
    return data


#: a Message record's fixed part: opcode, record length, channel id, sequence, log time, publish time.
#: Packed here rather than with mcap.records.Message, which takes the payload as one bytes object and
#: copies it into its builder: a chunk keeps each message's received CDR bytes as they are (os.writev).
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
#: a Chunk record's fixed part: opcode, record length, message start and end time, uncompressed size and CRC
#: (mcap.records.Chunk would need the compressed payload joined into one bytes object first)
_CHUNK_HEAD = struct.Struct("<BQQQQI")
_IOV_MAX = max(min(os.sysconf("SC_IOV_MAX") if hasattr(os, "sysconf") else 1024, 1024), 16)  # -1: unknown


class _ChunkRecords:
    """The open chunk's records as a list of byte strings. A message's CDR bytes are kept as received,
    not copied into a growing buffer: they are joined once for compression and written as they are
    (os.writev) without it. The layouts are the MCAP specification's; the mcap library reads them back
    in the tests."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.count = 0  # bytes of records so far (the next record's offset in the chunk)

    def add_record(self, record: Any) -> None:
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self.parts.append(data)
        self.count += len(data)

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes) -> None:
        self.parts.append(_MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                                             publish_time))
        self.parts.append(data)
        self.count += _MESSAGE_HEAD.size + len(data)


class _McapFile:
    """One MCAP file being written: header, chunks, then the summary. Counts only what is on disk.

    The recorder writes its files through it, and :func:`..reader.recover` its recovered
    ones, so both end the same way (:meth:`finish`).
    """

    def __init__(self, path: Path, compression: str, profile: str = PROFILE, library: str = LIBRARY):
        self.path = path
        self.name = path.name  # the file's name once finished (recover() writes under a temporary one)
        self.compression = compression
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
        self._fd: int | None = os.open(path, flags, 0o644)
        try:
            # held until the file is closed: recover_unfinished() leaves a locked file alone
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            pass  # a file system without flock: the file is written all the same
        self.size = 0  # bytes on disk
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.schema_ids: dict[str, int] = {}  # type name -> id
        self.channel_ids: dict[str, int] = {}  # topic -> id
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        # Metadata and Attachment records not yet on disk: (record bytes, offset -> its index record);
        # they go out with the next chunk, or with the summary
        self._pending_records: list[tuple[bytes, Any]] = []
        self.message_count = 0  # messages on disk
        self.copies = 0  # of them, copies of latched messages (McapRecorder._write_copies)
        self._channel_counts: dict[int, int] = {}
        self._start_time = 0
        self._end_time = 0
        self._raw_bytes = 0  # uncompressed and compressed chunk bytes on disk (for the size estimate)
        self._compressed_bytes = 0
        self.first_log_time: int | None = None  # of the first message accepted (on disk or in the open chunk)
        self._reset_chunk()
        header = RecordBuilder()
        header.write(MAGIC)
        Header(profile, library).write(header)
        try:
            self._append(header.end())
        except OSError:
            self.abort()
            try:
                os.unlink(path)  # our own, still empty file
            except OSError:
                pass
            raise

    def _reset_chunk(self) -> None:
        self._chunk = _ChunkRecords()
        self._chunk_index: dict[int, list[tuple[int, int]]] = {}
        self.pending_messages = 0
        self.pending_copies = 0
        self._chunk_start = 0
        self._chunk_end = 0

    # -------------------------------------------------------------- content

    @property
    def pending_bytes(self) -> int:
        return self._chunk.count

    @property
    def pending_own(self) -> int:
        """Messages of the open chunk that are not copies of latched ones."""
        return self.pending_messages - self.pending_copies

    @property
    def own_messages(self) -> int:
        """Messages on disk that are not copies of latched ones."""
        return self.message_count - self.copies

    @property
    def chunk_start_time(self) -> int:
        return self._chunk_start

    @property
    def estimated_size(self) -> int:
        ratio = self._compressed_bytes / self._raw_bytes if self._raw_bytes else 1.0
        return self.size + int(self._chunk.count * ratio)

    def add_schema(self, name: str, data: bytes, encoding: str = SCHEMA_ENCODING) -> int:
        schema = Schema(id=len(self.schemas) + 1, data=data, encoding=encoding, name=name)
        self.schemas[schema.id] = schema
        self.schema_ids[name] = schema.id
        self._chunk.add_record(schema)
        return schema.id

    def add_channel(self, topic: str, schema_id: int, metadata: dict[str, str],
                    message_encoding: str = MESSAGE_ENCODING) -> int:
        channel = Channel(id=len(self.channels) + 1, topic=topic, message_encoding=message_encoding,
                          metadata=dict(metadata), schema_id=schema_id)
        self.channels[channel.id] = channel
        self.channel_ids[topic] = channel.id
        self._chunk.add_record(channel)
        return channel.id

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes,
                    copy: bool = False) -> None:
        offset = self._chunk.count
        self._chunk.add_message(channel_id, sequence, log_time, publish_time, data)
        self._chunk_index.setdefault(channel_id, []).append((log_time, offset))
        if self.pending_messages == 0:
            self._chunk_start = self._chunk_end = log_time
        else:
            self._chunk_start = min(self._chunk_start, log_time)
            self._chunk_end = max(self._chunk_end, log_time)
        self.pending_messages += 1
        self.pending_copies += copy
        if self.first_log_time is None:
            self.first_log_time = log_time

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """A Metadata record, written before the next chunk (or with the summary)."""
        out = RecordBuilder()
        Metadata(name=name, metadata=dict(metadata)).write(out)
        data = out.end()
        self._pending_records.append((data, lambda offset: MetadataIndex(offset, len(data), name)))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        """An Attachment record, written before the next chunk (or with the summary)."""
        out = RecordBuilder()
        Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type,
                   data=data).write(out)
        record = out.end()
        self._pending_records.append((record, lambda offset: AttachmentIndex(
            offset, len(record), log_time, create_time, len(data), name, media_type)))

    def closing_metadata(self) -> list[tuple[str, dict[str, str]]]:
        """(name, metadata) of the Metadata records every finished file carries, written by finish() after
        the last chunk, from what the file holds then: the ``rosbag2`` record (:meth:`rosbag2_metadata`).

        A recovered file is finished by the same finish(), so it carries them too; recover() does not
        copy a record of one of these names from its input (the names do not depend on the content).
        """
        return [(ROSBAG2_METADATA, {"serialized_metadata": self.rosbag2_metadata()})]

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the file's ``rosbag2`` Metadata record, as rosbag2's MCAP storage
        writes it in Jazzy (rosbag2_storage_mcap/src/mcap_storage.cpp, ``MCAPStorage::update_metadata``: the
        BagMetadata encoded by rosbag2_storage/include/rosbag2_storage/yaml.hpp, whose root keys are version,
        storage_identifier, duration, starting_time, message_count, topics_with_message_count, ...; the same
        mapping that a bag's metadata.yaml holds under ``rosbag2_bagfile_information``). Message counts are those
        of the file's Statistics record; offered_qos_profiles is the channel's own (version-9 names) as a list."""
        import yaml

        topics = []
        for channel in self.channels.values():
            schema = self.schemas.get(channel.schema_id)
            qos = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "[]")) or []
            topics.append({"topic_metadata": {
                "name": channel.topic, "type": schema.name if schema else "",
                "serialization_format": channel.message_encoding, "offered_qos_profiles": qos,
                "type_description_hash": channel.metadata.get("topic_type_hash", "")},
                "message_count": self._channel_counts.get(channel.id, 0)})
        duration = {"nanoseconds": max(0, self._end_time - self._start_time)}
        start = {"nanoseconds_since_epoch": self._start_time}
        doc = {
            "version": ROSBAG2_VERSION, "storage_identifier": "mcap", "duration": duration, "starting_time": start,
            "message_count": self.message_count, "topics_with_message_count": topics,
            "compression_format": "", "compression_mode": "", "relative_file_paths": [self.name],
            "files": [{"path": self.name, "starting_time": dict(start), "duration": dict(duration),  # no YAML aliases
                       "message_count": self.message_count}],
            "custom_data": {}, "ros_distro": ROS_DISTRO,
        }
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False).rstrip("\n")

    def _take_pending(self, start: int) -> tuple[list[bytes], list[Any]]:
        """The pending records as bytes to write at offset start, and their index records."""
        parts, indexes = [], []
        for data, index in self._pending_records:
            indexes.append(index(start))
            parts.append(data)
            start += len(data)
        return parts, indexes

    def _count_indexes(self, indexes: list[Any]) -> None:
        self._pending_records = []
        for index in indexes:
            (self._metadata_indexes if isinstance(index, MetadataIndex) else self._attachment_indexes).append(index)

    # -------------------------------------------------------------- disk

    def _append(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self.size += n
            view = view[n:]

    def _append_parts(self, parts: list[bytes]) -> None:
        """Append byte strings in order, as few system calls as os.writev allows."""
        views = [memoryview(p) for p in parts if len(p)]
        first = 0
        while first < len(views):
            n = os.writev(self._fd, views[first:first + _IOV_MAX])
            self.size += n
            while first < len(views) and n >= len(views[first]):
                n -= len(views[first])
                first += 1
            if n:
                views[first] = views[first][n:]

    def _append_or_cut(self, data: bytes | list[bytes]) -> None:
        """Append data (bytes, or a list of them); if that fails, cut the file back to where it was and
        re-raise."""
        good = self.size
        try:
            if isinstance(data, list):
                self._append_parts(data)
            else:
                self._append(data)
        except OSError:
            try:
                os.ftruncate(self._fd, good)
                os.lseek(self._fd, good, os.SEEK_SET)  # the next write goes where the file now ends
                self.size = good
            except OSError:
                pass
            raise

    def flush_chunk(self) -> None:
        """Write the pending Metadata and Attachment records, the open chunk and its message indexes
        (nothing if the chunk holds no message).

        On OSError the open chunk's messages and those records are gone (pending_messages
        tells how many messages there were before the call) and the file ends at the
        previous chunk.
        """
        if self.pending_messages == 0:
            return
        raw_size = self._chunk.count
        if self.compression == "none":
            crc = 0
            for part in self._chunk.parts:
                crc = zlib.crc32(part, crc)
            payload = self._chunk.parts
            payload_size = raw_size
        else:
            raw = b"".join(self._chunk.parts)
            crc = zlib.crc32(raw)
            payload = [_compress(self.compression, raw)]
            payload_size = len(payload[0])
            del raw
        compression = b"" if self.compression == "none" else self.compression.encode()
        head_rest = struct.pack("<I", len(compression)) + compression + struct.pack("<Q", payload_size)
        record_length = _CHUNK_HEAD.size - 9 + len(head_rest) + payload_size
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, record_length, self._chunk_start, self._chunk_end, raw_size,
                                crc) + head_rest
        chunk_length = 9 + record_length
        records_before, record_indexes = self._take_pending(self.size)
        start = self.size + sum(len(r) for r in records_before)
        out = RecordBuilder()
        offsets: dict[int, int] = {}
        counts: dict[int, int] = {}
        for channel_id, records in self._chunk_index.items():
            offsets[channel_id] = start + chunk_length + out.count
            counts[channel_id] = len(records)
            MessageIndex(channel_id=channel_id, records=records).write(out)
        index = ChunkIndex(message_start_time=self._chunk_start, message_end_time=self._chunk_end,
                           chunk_start_offset=start, chunk_length=chunk_length, message_index_offsets=offsets,
                           message_index_length=out.count, compression=compression.decode(),
                           compressed_size=payload_size, uncompressed_size=raw_size)
        n, copies = self.pending_messages, self.pending_copies
        chunk_start, chunk_end = self._chunk_start, self._chunk_end
        self._reset_chunk()
        self._pending_records = []
        self._append_or_cut([*records_before, head, *payload, out.end()])
        # on disk: count it
        self._count_indexes(record_indexes)
        self._chunk_indexes.append(index)
        self.copies += copies
        if self.message_count == 0:
            self._start_time, self._end_time = chunk_start, chunk_end
        else:
            self._start_time = min(self._start_time, chunk_start)
            self._end_time = max(self._end_time, chunk_end)
        self.message_count += n
        for channel_id, count in counts.items():
            self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + count
        self._raw_bytes += raw_size
        self._compressed_bytes += payload_size

    def discard_chunk(self) -> None:
        self._reset_chunk()

    def finish(self, sync: bool = False) -> None:
        """Write the open chunk, the pending and closing Metadata records, DataEnd, the summary, the footer
        and the closing magic; close. sync: fsync before closing."""
        self.flush_chunk()
        pending = list(self._pending_records)
        for name, metadata in self.closing_metadata():
            self.add_metadata(name, metadata)
        records, record_indexes = self._take_pending(self.size)
        self._pending_records = pending  # a finish that fails and is tried again writes the closing ones once
        records_data = b"".join(records)
        data_end = RecordBuilder()
        DataEnd(data_section_crc=0).write(data_end)
        summary_start = self.size + len(records_data) + data_end.count
        summary = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[Any]) -> None:
            begin = summary.count
            for record in records:
                record.write(summary)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                        group_length=summary.count - begin))

        metadata_indexes = self._metadata_indexes + [i for i in record_indexes if isinstance(i, MetadataIndex)]
        attachment_indexes = self._attachment_indexes + [i for i in record_indexes
                                                         if isinstance(i, AttachmentIndex)]
        stats = Statistics(
            message_count=self.message_count, schema_count=len(self.schemas), channel_count=len(self.channels),
            attachment_count=len(attachment_indexes), metadata_count=len(metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=dict(self._channel_counts),
        )
        group(Opcode.SCHEMA, list(self.schemas.values()))
        group(Opcode.CHANNEL, list(self.channels.values()))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, attachment_indexes)
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in groups:
            offset.write(summary)
        summary_data = summary.end()
        crc = zlib.crc32(summary_data)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(footer)
        # records, DataEnd, summary, footer and magic in one write: all there, or the file ends at its last chunk
        self._append_or_cut(records_data + data_end.end() + summary_data + footer.end() + MAGIC)
        self._count_indexes(record_indexes)
        if sync:
            os.fsync(self._fd)
        self.abort()

    def abort(self) -> None:
        if self._fd is not None:
            try:
                os.close(self._fd)
            except OSError:
                pass
            self._fd = None


@dataclass
class _Topic:
    topic: str
    type_name: str
    definition: bytes
    metadata: dict[str, str]
    latched: bool = False
    sequence: int = 0
    written: int = field(default=0)
    #: latched topics: the last message (CDR bytes, publish time, sequence number; None: never in a file)
    last: tuple[bytes, int, int | None] | None = None


def is_transient_local(qos: Any) -> bool:
    """Whether a QoS profile (rclpy QoSProfile, or a list of them) has transient-local ("latched") durability."""
    profiles = list(qos) if isinstance(qos, (list, tuple)) else [qos]
    return bool(profiles) and all(getattr(getattr(p, "durability", None), "name", "") == "TRANSIENT_LOCAL"
                                  for p in profiles)


class McapRecorder:
    """Records serialized ROS 2 messages into MCAP files (see the module notes).

    directory: created if missing. prefix: start of the file names. split_size_bytes,
    split_duration_s: start a new file at this size (bytes) or span of log time (s);
    0 = never. compression: "zstd", "lz4" or "none". chunk_size: uncompressed bytes per
    chunk. chunk_duration_s: a chunk is also completed once it spans this much log time,
    which bounds what a crash can lose.

    Never raises for I/O problems (see ``last_error``); raises ValueError for invalid
    arguments and RecordingError from :meth:`add_topic` for a type that is not installed.
    Thread-safe. Every file starts with the last message of each latched topic (module notes).
    """

    def __init__(self, directory: str | os.PathLike[str], prefix: str = "gear_dynamics", split_size_bytes: int = 0,
                 split_duration_s: float = 0.0, compression: str | None = "zstd", chunk_size: int = 1 << 20,
                 *, chunk_duration_s: float = 1.0):
        compression = "none" if compression in (None, "") else str(compression).lower()
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression = {compression!r}: allowed: {', '.join(COMPRESSIONS)}")
        for name, value in (("split_size_bytes", split_size_bytes), ("split_duration_s", split_duration_s),
                            ("chunk_duration_s", chunk_duration_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{name} = {value!r}: allowed: a number >= 0 (0 = off)")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f"chunk_size = {chunk_size!r}: allowed: an integer >= 1 (bytes)")
        if not prefix or "/" in prefix or os.sep in prefix:
            raise ValueError(f"prefix = {prefix!r}: allowed: a non-empty file name prefix without '/'")
        self._directory = Path(directory)
        self._prefix = prefix
        self._split_size = int(split_size_bytes)
        self._split_ns = round(split_duration_s * 1e9)
        self._compression = compression
        self._chunk_size = chunk_size
        self._chunk_ns = round(chunk_duration_s * 1e9)
        self._stamp = time.strftime("%Y_%m_%d-%H_%M_%S")
        self._index = 0
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._file: _McapFile | None = None
        self._files: list[str] = []
        self._closed_bytes = 0
        self._written = 0
        self._dropped = 0
        self._errors = 0
        self._last_error: str | None = None
        self._healthy = True
        self._closed = False
        with self._lock:
            self._open_next()

    # ------------------------------------------------------------------ state

    @property
    def files(self) -> list[str]:
        """Paths of every file this recorder created, in order (the last may still be open)."""
        with self._lock:
            return list(self._files)

    @property
    def current_file(self) -> str | None:
        with self._lock:
            return str(self._file.path) if self._file is not None else None

    @property
    def messages_written(self) -> int:
        """Messages accepted into a file (on disk, or in the open chunk that the next flush writes)."""
        return self._written

    @property
    def messages_dropped(self) -> int:
        """Messages refused while not healthy, and those of an open chunk lost in a failed write."""
        return self._dropped

    @property
    def bytes_written(self) -> int:
        """Bytes on disk in all files of this recorder."""
        with self._lock:
            return self._closed_bytes + (self._file.size if self._file is not None else 0)

    @property
    def last_error(self) -> str | None:
        """The most recent I/O error, what it cost and what to do; None if there was none (kept after retry())."""
        return self._last_error

    @property
    def error_count(self) -> int:
        return self._errors

    @property
    def healthy(self) -> bool:
        """True while messages are being written; False after an I/O error until a retry() succeeds."""
        return self._healthy and not self._closed

    @property
    def closed(self) -> bool:
        return self._closed

    # ------------------------------------------------------------------ topics and messages

    def add_topic(self, topic: str, type_name: str, qos: Any = None, *, latched: bool | None = None) -> None:
        """Register a topic (fully qualified name) of a message type, with the QoS its publisher offers if known.

        latched: repeat its last message at the start of every later file; None: if the QoS
        is transient local. Adding the same topic again with the same type is a no-op (the
        first QoS stays).
        """
        name = normalise_topic(topic)
        package, namespace, type_ = split_type_name(type_name)
        full_type = f"{package}/{namespace}/{type_}"
        with self._lock:
            known = self._topics.get(name)
            if known is not None:
                if known.type_name != full_type:
                    raise ValueError(f"topic {name!r} was added as {known.type_name}; cannot add it as {full_type}")
                return
            metadata: dict[str, str] = {}
            if qos is not None:
                metadata["offered_qos_profiles"] = offered_qos_profiles(qos)
            hash_string = type_hash(full_type)
            if hash_string:
                metadata["topic_type_hash"] = hash_string
            entry = _Topic(name, full_type, message_definition(full_type).encode(), metadata,
                           is_transient_local(qos) if latched is None else bool(latched))
            self._topics[name] = entry
            if self._file is not None:
                self._register(self._file, entry)

    def write(self, topic: str, serialized: bytes, log_time_ns: int, publish_time_ns: int) -> bool:
        """Append one CDR-serialized message; True if it was accepted, False if dropped (not healthy).

        log_time_ns: when it was received (drives playback); publish_time_ns: when it was
        sent (use log_time_ns if unknown). Raises KeyError for a topic never added.
        """
        name = normalise_topic(topic)
        with self._lock:
            entry = self._topics.get(name)
            if entry is None:
                raise KeyError(f"topic {name!r} was not added; call add_topic({name!r}, type_name) first")
            log_time, publish_time = int(log_time_ns), int(publish_time_ns)
            if self._closed or not self._healthy or self._file is None:
                return self._drop(entry, serialized, publish_time)
            f = self._file
            if f.first_log_time is not None and self._split_due(f, log_time):
                if not self._rotate():
                    return self._drop(entry, serialized, publish_time)
                f = self._file
            data = bytes(serialized)
            if f.first_log_time is None:
                self._write_copies(f, log_time, entry)
            entry.sequence = (entry.sequence + 1) & 0xFFFFFFFF
            f.add_message(f.channel_ids[name], entry.sequence, log_time, publish_time, data)
            if entry.latched:
                entry.last = (data, publish_time, entry.sequence)
            self._written += 1
            entry.written += 1
            if f.pending_bytes >= self._chunk_size or (self._chunk_ns and log_time - f.chunk_start_time
                                                       >= self._chunk_ns):
                self._flush_chunk(f)
            return True

    def hold_latched(self, topic: str, serialized: bytes, publish_time_ns: int) -> None:
        """Take a message of a latched topic as its last one without writing it now: the next file to start
        (or the current one, before its first message) begins with it. For state received while
        no recorder was running. Raises KeyError for a topic never added, ValueError for one not latched.
        """
        name = normalise_topic(topic)
        with self._lock:
            entry = self._topics.get(name)
            if entry is None:
                raise KeyError(f"topic {name!r} was not added; call add_topic({name!r}, type_name) first")
            if not entry.latched:
                raise ValueError(f"topic {name!r} is not latched; add it with a transient-local QoS or latched=True")
            entry.last = (bytes(serialized), int(publish_time_ns), None)

    def flush(self) -> None:
        """Write the open chunk to disk now (makes everything so far survive a crash)."""
        with self._lock:
            if self._file is not None and self._healthy:
                self._flush_chunk(self._file)

    def close(self) -> None:
        """Finish the current file (chunk, summary, footer). Idempotent; never raises for I/O problems."""
        with self._lock:
            if self._closed:
                return
            if self._file is not None:
                self._finish_current()
            self._closed = True

    def retry(self) -> bool:
        """After an error, try to start a new file; True if the recorder is healthy again (or still is)."""
        with self._lock:
            if self._closed:
                return False
            if self._healthy and self._file is not None:
                return True
            short = self._space_shortfall()
            if short:
                self._fail(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), short, lost=0)
                return False
            if self._open_next():
                self._healthy = True
                return True
            return False

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else ("healthy" if self._healthy else f"failed: {self._last_error}")
        return (f"McapRecorder({str(self._directory)!r}, files={len(self._files)}, "
                f"messages_written={self._written}, {state})")

    # ------------------------------------------------------------------ internals (lock held)

    def _register(self, f: _McapFile, entry: _Topic) -> None:
        schema_id = f.schema_ids.get(entry.type_name) or f.add_schema(entry.type_name, entry.definition)
        f.add_channel(entry.topic, schema_id, entry.metadata)

    def _drop(self, entry: _Topic, serialized: bytes, publish_time: int) -> bool:
        """Count a message that is not written; a latched one still becomes the state the next file starts with."""
        if entry.latched:
            entry.last = (bytes(serialized), publish_time, None)
        self._dropped += 1
        return False

    def _write_copies(self, f: _McapFile, log_time: int, first: _Topic) -> None:
        """Before the first message of a file (first, at log_time): a copy of the last message of every
        other latched topic, so that the file stands alone.

        A copy keeps the original's publish time (when it was sent) and sequence number (so that it is
        recognisable as the same message), but gets the log time of the file's first message: playback
        (replay, ros2 bag play) paces by log time from a file's first message, so an original log time
        from long before would hold every message of the file back by that much and stretch the file's
        time span; at the first message's time the state is in place when the file's data begins, as
        rosbag2's repeated transient-local messages are (ros2/rosbag2#2386).
        """
        copies: dict[str, str] = {}
        for entry in self._topics.values():
            if not entry.latched or entry.last is None or entry is first:
                continue
            data, publish_time, sequence = entry.last
            if sequence is None:  # never in a file (dropped, or held): it gets its number now
                entry.sequence = sequence = (entry.sequence + 1) & 0xFFFFFFFF
                entry.last = (data, publish_time, sequence)
            f.add_message(f.channel_ids[entry.topic], sequence, log_time, publish_time, data, copy=True)
            copies[entry.topic] = str(sequence)
        if copies:
            f.add_metadata(LATCHED_COPIES, copies)

    def _space_shortfall(self) -> str | None:
        """Why a new file should not be started now (less free space than a chunk and the summary need), or
        None; None also where free space cannot be told (the file is then tried)."""
        try:
            st = os.statvfs(self._directory)
        except OSError:
            return None
        free = st.f_bavail * st.f_frsize
        registered = sum(len(e.definition) + len(e.topic) + sum(len(k) + len(v) for k, v in e.metadata.items())
                         for e in self._topics.values())
        needed = self._chunk_size + 2 * registered + _SUMMARY_RESERVE  # schemas and channels: chunk and summary
        if free >= needed:
            return None
        return (f"starting a new file in {str(self._directory)!r}: {free} bytes free, a file needs at least "
                f"{needed} (one chunk and the summary); no file started")

    def _split_due(self, f: _McapFile, log_time: int) -> bool:
        if self._split_size and f.estimated_size >= self._split_size:
            return True
        return bool(self._split_ns and f.first_log_time is not None and log_time - f.first_log_time >= self._split_ns)

    def _open_next(self) -> bool:
        path = None
        try:
            self._directory.mkdir(parents=True, exist_ok=True)
            while True:
                path = self._directory / f"{self._prefix}_{self._stamp}_{self._index}.mcap"
                self._index += 1
                try:
                    f = _McapFile(path, self._compression)
                    break
                except FileExistsError:
                    if self._index > 100_000:
                        raise
        except OSError as err:
            where = path if path is not None else self._directory
            self._fail(err, f"cannot create a recording file {str(where)!r}", lost=0)
            return False
        for entry in self._topics.values():
            self._register(f, entry)
        self._file = f
        self._files.append(str(path))
        return True

    def _flush_chunk(self, f: _McapFile) -> bool:
        pending = f.pending_own
        try:
            f.flush_chunk()
            return True
        except OSError as err:
            self._fail(err, f"writing a chunk to {str(f.path)!r}", lost=pending)
            return False

    def _finish_current(self) -> bool:
        f = self._file
        pending = f.pending_own
        try:
            f.finish()
        except OSError as err:
            self._fail(err, f"finishing {str(f.path)!r}", lost=pending)
            return False
        self._closed_bytes += f.size
        self._file = None
        return True

    def _rotate(self) -> bool:
        return self._finish_current() and self._open_next()

    def _fail(self, err: OSError, during: str, lost: int) -> None:
        self._errors += 1
        self._written -= lost
        self._dropped += lost
        code = errno.errorcode.get(err.errno, str(err.errno)) if err.errno is not None else type(err).__name__
        reason = err.strerror or str(err)
        f = self._file
        kept = ""
        if f is not None and f.own_messages == 0:
            # nothing of its own reached the disk: an empty file would only eat the space that is left
            f.abort()
            try:
                os.unlink(f.path)
                self._files.remove(str(f.path))
                kept = f"; {str(f.path)!r}, which had no message on disk yet, was removed"
            except (OSError, ValueError):
                self._closed_bytes += f.size
            self._file = None
        elif f is not None:
            # the file already ends at its last complete chunk: finish it there if the summary still fits
            f.discard_chunk()
            try:
                f.finish()
                kept = f"; {str(f.path)!r} was finished with the {f.message_count} messages on disk"
            except OSError:
                f.abort()
                kept = (f"; {str(f.path)!r} ends after its last complete chunk ({f.message_count} messages) "
                        "without a summary: read_messages() reads it, recover() finalises it")
            self._closed_bytes += f.size
            self._file = None
        lost_text = f", {lost} messages of the open chunk lost" if lost else ""
        self._last_error = (f"{during}: {reason} ({code}); recording stopped{lost_text}{kept}; "
                            "earlier files are intact; a retry starts a new file")
        self._healthy = False


__all__ = ["LATCHED_COPIES", "McapRecorder", "RecordingError", "is_transient_local", "normalise_topic"]
