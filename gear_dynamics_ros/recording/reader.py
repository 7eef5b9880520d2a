"""Reading MCAP recordings: finalised files, and files cut at any byte or killed while being written.

The file is read record by record from the start (the summary is not needed): every
complete record, and every chunk whose length, decompression and CRC check out, is
used; reading stops at the first incomplete or malformed record, and
:class:`ReadReport` tells how many bytes after it could not be read. A corrupt chunk
whose framing is intact is skipped (and counted) and reading goes on after it.
Messages come in file order, i.e. the order they were written.

Errors that make a file unusable raise :class:`RecordingError` (a clear message with the
file name): a missing file, an empty one, one that is not MCAP, a message type that is
not installed, a message encoding other than cdr.

Recovery (:func:`recover`, ``gear-dynamics recover``) rewrites what is readable into a
finalised file, in place or elsewhere; :func:`recover_unfinished` does it for every
unfinished file of a recorder's directory that no running recorder holds.
"""

from __future__ import annotations

import fcntl
import io
import logging
import os
import struct
import time
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .errors import RecordingError
from .schemas import MESSAGE_ENCODING, message_class
from .writer import LATCHED_COPIES

LOGGER = logging.getLogger("gear_dynamics_ros.recording")
MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")

_READERS = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.METADATA: Metadata.read,
    Opcode.METADATA_INDEX: MetadataIndex.read,
    Opcode.SUMMARY_OFFSET: SummaryOffset.read,
    Opcode.DATA_END: DataEnd.read,
}


_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"unknown record (opcode 0x{opcode:02x})"


def _parse(opcode: int, body: bytes) -> Any:
    """The record of one opcode and body; None for opcodes this reader skips. Raises on malformed data."""
    if opcode == Opcode.MESSAGE:
        return Message.read(ReadDataStream(io.BytesIO(body)), len(body))
    reader = _READERS.get(opcode)
    return None if reader is None else reader(ReadDataStream(io.BytesIO(body)))


@dataclass(frozen=True)
class ChannelInfo:
    """A channel and its schema: topic, type ('pkg/msg/Type'), encodings, metadata, schema text."""

    id: int
    topic: str
    type_name: str
    message_encoding: str
    metadata: dict[str, str]
    schema_encoding: str = ""
    schema_data: bytes = b""


class RecordedMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    message: Any


@dataclass
class ReadReport:
    """What a pass over a file found. unreadable_bytes: bytes that could not be read (0 for a sound file)."""

    path: str
    file_bytes: int = 0
    readable_bytes: int = 0  # from the start to the end of the last complete record
    skipped_bytes: int = 0  # corrupt chunks skipped on the way
    finalised: bool = False  # footer and closing magic present
    messages: int = 0
    chunks: int = 0
    problems: list[str] = field(default_factory=list)
    #: messages that repeat latched state at the start of a split file (counted in messages when read)
    latched_copies: int = 0
    skipped_chunks: int = 0

    @property
    def unreadable_bytes(self) -> int:
        return self.file_bytes - self.readable_bytes + self.skipped_bytes

    @property
    def complete(self) -> bool:
        return self.finalised and not self.problems

    def describe(self) -> str:
        if self.complete:
            return f"{self.path}: {self.messages} messages, finalised"
        state = "finalised" if self.finalised else "not finalised (no footer: truncated or still being written)"
        return (f"{self.path}: {self.messages} messages read from {self.chunks} chunks; {state}; "
                f"{self.unreadable_bytes} of {self.file_bytes} bytes unreadable"
                + (f" ({'; '.join(self.problems)})" if self.problems else ""))


class McapRecording:
    """One MCAP file. Opening checks that it exists, is not empty and starts like an MCAP file."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        name = str(self.path)
        if self.path.is_dir():
            inside = sorted(p.name for p in self.path.glob("*.mcap"))
            hint = f"; pass one of its .mcap files: {', '.join(inside[:5])}" if inside else " (no .mcap files in it)"
            raise RecordingError(f"is a directory, not an MCAP file{hint}", name)
        try:
            self.size = self.path.stat().st_size
            with open(self.path, "rb") as f:
                start = f.read(len(MAGIC))
        except FileNotFoundError:
            raise RecordingError("no such file", name) from None
        except OSError as err:
            raise RecordingError(f"cannot be read: {err.strerror or err}", name) from None
        if self.size == 0:
            raise RecordingError("empty file (0 bytes): not an MCAP recording", name)
        if not MAGIC.startswith(start[: len(MAGIC)]) or (len(start) == len(MAGIC) and start != MAGIC):
            raise RecordingError(f"not an MCAP file: it starts with {start!r}, an MCAP file with {MAGIC!r}", name)
        self.header: Header | None = None

    # ------------------------------------------------------------------ records

    def records(self, report: ReadReport | None = None) -> Iterator[Any]:
        """Every readable record in file order, chunks opened into their schemas, channels and messages.

        Fills report (a fresh one if None) as it goes; never raises for truncated or
        corrupt data.
        """
        report = report if report is not None else ReadReport(str(self.path))
        with open(self.path, "rb") as f:
            self.size = os.fstat(f.fileno()).st_size  # a file still being written: what is there now
            report.path, report.file_bytes = str(self.path), self.size
            magic = f.read(len(MAGIC))
            if magic != MAGIC:
                report.readable_bytes = 0
                report.problems.append(f"the file ends inside the MCAP magic ({len(magic)} bytes)")
                return
            pos = report.readable_bytes = len(MAGIC)
            while True:
                if pos == self.size:
                    report.problems.append(f"the file ends after {pos} bytes without a footer")
                    return
                head = f.read(_RECORD_HEADER.size)
                if len(head) < _RECORD_HEADER.size:
                    report.problems.append(f"the file ends inside a record header at byte {pos}")
                    return
                opcode, length = _RECORD_HEADER.unpack(head)
                name = _opcode_name(opcode)
                if opcode not in _KNOWN_OPCODES and opcode < 0x80:  # reserved: the framing itself is broken
                    report.problems.append(f"{name} at byte {pos}: not an MCAP record (corrupt data)")
                    return
                left = self.size - pos - _RECORD_HEADER.size
                if length > left:
                    report.problems.append(f"{name} record at byte {pos} is {length} bytes long but the file has "
                                           f"{left} bytes left (truncated)")
                    return
                body = f.read(length)
                end = pos + _RECORD_HEADER.size + length
                try:
                    record = _parse(opcode, body)
                except Exception as err:  # noqa: BLE001 - malformed bytes raise many kinds of error
                    # its length was plausible: skip it and go on with the next record
                    report.problems.append(f"malformed {name} record at byte {pos} skipped: "
                                           f"{type(err).__name__} {err}")
                    report.skipped_bytes += end - pos
                    record = None
                if isinstance(record, Chunk):
                    inner, problem = _open_chunk(record)
                    if problem is not None:
                        report.problems.append(f"chunk at byte {pos} skipped: {problem}")
                        report.skipped_bytes += end - pos
                        report.skipped_chunks += 1
                    else:
                        report.chunks += 1
                        yield from inner
                elif isinstance(record, Header):
                    self.header = record
                    yield record
                elif record is not None:
                    yield record
                pos = report.readable_bytes = end
                if isinstance(record, Footer):
                    closing = f.read(len(MAGIC))
                    if closing == MAGIC:
                        report.finalised = True
                        report.readable_bytes = pos + len(MAGIC)
                        if report.readable_bytes < self.size:
                            report.problems.append(f"{self.size - report.readable_bytes} bytes after the closing "
                                                   "magic")
                    else:
                        report.problems.append("the footer is not followed by the closing magic")
                    return

    def iter_raw(self, topics: Iterable[str] | None = None, report: ReadReport | None = None,
                 latched_copies: bool = True) -> Iterator[tuple[ChannelInfo, Message]]:
        """(channel, message record) of every readable message, in file order; topics: only these.

        latched_copies=False leaves out the copies of latched messages that a split file
        starts with (its ``gear_dynamics_ros.latched_copies`` Metadata record names them):
        for reading the files of one recording one after another, each message once.
        """
        wanted = _topic_filter(topics)
        report = report if report is not None else ReadReport(str(self.path))
        schemas: dict[int, Schema] = {}
        channels: dict[int, ChannelInfo] = {}
        unknown: dict[int, int] = {}
        copies: dict[str, int] = {}  # topic -> sequence number of its copy, until the copy is seen
        for record in self.records(report):
            if isinstance(record, Message):
                info = channels.get(record.channel_id)
                if info is None:
                    unknown[record.channel_id] = unknown.get(record.channel_id, 0) + 1
                    continue
                # a copy is the first message of its topic in the file
                if copies and copies.pop(info.topic, None) == record.sequence:
                    report.latched_copies += 1
                    if not latched_copies:
                        continue
                if wanted is None or info.topic in wanted:
                    report.messages += 1
                    yield info, record
            elif isinstance(record, Metadata) and record.name == LATCHED_COPIES:
                for topic, sequence in record.metadata.items():
                    try:
                        copies[topic] = int(sequence)
                    except ValueError:
                        report.problems.append(f"{LATCHED_COPIES} metadata: sequence {sequence!r} of {topic!r} "
                                               "is not a number; ignored")
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = _channel_info(record, schemas.get(record.schema_id))
        for channel_id, count in unknown.items():
            report.problems.append(f"{count} messages on channel id {channel_id}, which has no Channel record")

    def messages(self, topics: Iterable[str] | None = None, report: ReadReport | None = None,
                 latched_copies: bool = True) -> Iterator[RecordedMessage]:
        """Decoded messages (rclpy objects) in file order; RecordingError for a type that cannot be decoded.
        latched_copies: as for :meth:`iter_raw`."""
        from rclpy.serialization import deserialize_message

        classes: dict[int, type] = {}
        for info, record in self.iter_raw(topics, report, latched_copies):
            cls = classes.get(info.id)
            if cls is None:
                cls = classes[info.id] = message_type(info, self.path)
            try:
                msg = deserialize_message(record.data, cls)
            except Exception as err:  # noqa: BLE001 - rclpy raises several kinds for bad CDR
                raise RecordingError(f"message at log time {record.log_time} ns on {info.topic!r} cannot be "
                                     f"deserialised as {info.type_name}: {err}", self.path) from None
            yield RecordedMessage(info.topic, info.type_name, record.log_time, record.publish_time, msg)

    def scan(self, topics: Iterable[str] | None = None) -> Scan:
        """One pass without decoding: channels, message counts and log-time range per channel, the report."""
        report = ReadReport(str(self.path))
        counts: dict[int, int] = {}
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        channels: dict[int, ChannelInfo] = {}
        for info, record in self.iter_raw(topics, report):
            channels[info.id] = info
            counts[info.id] = counts.get(info.id, 0) + 1
            first.setdefault(info.id, record.log_time)
            last[info.id] = record.log_time
        return Scan(channels, counts, first, last, report)


@dataclass
class Scan:
    """What :meth:`McapRecording.scan` found (channels with at least one message)."""

    channels: dict[int, ChannelInfo]
    message_counts: dict[int, int]
    first_log_time: dict[int, int]
    last_log_time: dict[int, int]
    report: ReadReport

    @property
    def start_ns(self) -> int | None:
        return min(self.first_log_time.values()) if self.first_log_time else None

    @property
    def end_ns(self) -> int | None:
        return max(self.last_log_time.values()) if self.last_log_time else None


def _open_chunk(chunk: Chunk) -> tuple[list[Any], str | None]:
    """(records of the chunk, None) or ([], what is wrong)."""
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            return [], f"unsupported compression {chunk.compression!r}"
    except Exception as err:  # noqa: BLE001
        return [], f"cannot decompress ({chunk.compression}): {err}"
    if len(data) != chunk.uncompressed_size:
        return [], f"{len(data)} bytes after decompression, the chunk says {chunk.uncompressed_size}"
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        return [], "CRC mismatch"
    records = []
    pos = 0
    while pos < len(data):
        if pos + _RECORD_HEADER.size > len(data):
            return [], f"a record header is cut at byte {pos} of the chunk"
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        body_start = pos + _RECORD_HEADER.size
        if body_start + length > len(data):
            return [], f"{_opcode_name(opcode)} at byte {pos} of the chunk runs past its end"
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            try:
                records.append(_parse(opcode, data[body_start: body_start + length]))
            except Exception as err:  # noqa: BLE001
                return [], f"malformed {_opcode_name(opcode)} at byte {pos} of the chunk: {err}"
        pos = body_start + length
    return records, None


def _channel_info(channel: Channel, schema: Schema | None) -> ChannelInfo:
    return ChannelInfo(
        id=channel.id, topic=channel.topic, type_name=schema.name if schema is not None else "",
        message_encoding=channel.message_encoding, metadata=dict(channel.metadata),
        schema_encoding=schema.encoding if schema is not None else "",
        schema_data=schema.data if schema is not None else b"",
    )


def _topic_filter(topics: Iterable[str] | str | None) -> set[str] | None:
    if topics is None:
        return None
    if isinstance(topics, str):
        topics = [topics]
    wanted = set()
    for t in topics:
        wanted.add(t)
        wanted.add(t if t.startswith("/") else "/" + t)
    return wanted


def message_type(info: ChannelInfo, path: str | os.PathLike[str] | None = None) -> type:
    """The rclpy class of a channel's messages; RecordingError if the encoding is not cdr or the type is missing."""
    if info.message_encoding != MESSAGE_ENCODING:
        raise RecordingError(f"topic {info.topic!r}: message encoding {info.message_encoding!r}; "
                             f"only {MESSAGE_ENCODING!r} (ROS 2) can be decoded", path)
    if not info.type_name:
        raise RecordingError(f"topic {info.topic!r} has no schema, so its message type is unknown", path)
    try:
        return message_class(info.type_name)
    except RecordingError as err:
        raise RecordingError(f"topic {info.topic!r}: {err.problem}", path) from None


def read_messages(path: str | os.PathLike[str], topics: Iterable[str] | None = None,
                  report: ReadReport | None = None, *, latched_copies: bool = True) -> Iterator[RecordedMessage]:
    """Yield (topic, type_name, log_time_ns, publish_time_ns, message) for every readable message.

    Works on finalised and on truncated files; at the end, if anything could not be read,
    logs a warning with the number of unreadable bytes (and fills report, if given).
    latched_copies=False: without the copies of latched messages a split file starts
    with (read the first file with them, the later ones without, to get each message once).
    Raises RecordingError for a missing, empty or non-MCAP file and for messages that
    cannot be decoded (type not installed, not cdr).
    """
    recording = McapRecording(path)
    report = report if report is not None else ReadReport(str(path))
    yield from recording.messages(topics, report, latched_copies)
    if not report.complete:
        LOGGER.warning(report.describe())


#: the footer record (opcode, length, summary start, summary offset start, CRC) and the closing magic
_FOOTER_TAIL = 1 + 8 + 8 + 8 + 4 + len(MAGIC)
#: a recorder's file changed less than this long ago is left alone by recover_unfinished: the moment between
#: a recorder creating its file and locking it
RECOVER_MIN_AGE_S = 1.0
RECOVERED_BY = "(recovered by gear_dynamics_ros)"
#: uncompressed bytes per chunk of a recovered file
RECOVER_CHUNK_SIZE = 1 << 20


def is_finalised(path: str | os.PathLike[str]) -> bool:
    """Whether a file ends with an MCAP footer and the closing magic (read from its last bytes only)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < 2 * len(MAGIC) + _FOOTER_TAIL:
                return False
            f.seek(size - _FOOTER_TAIL)
            tail = f.read(_FOOTER_TAIL)
    except OSError:
        return False
    opcode, length = _RECORD_HEADER.unpack_from(tail)
    return tail.endswith(MAGIC) and opcode == Opcode.FOOTER and length == 20


def _held_by_a_writer(fd: int, exclusive: bool) -> bool:
    """True if another open file description holds the advisory lock a McapRecorder keeps on its file;
    otherwise the lock is taken on fd (released when fd is closed)."""
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False  # no flock on this file system: nothing to tell
    return False


@dataclass
class RecoveryReport(ReadReport):
    """What :func:`recover` kept: the pass over the input (a ReadReport) and the output written."""

    out_path: str = ""
    channels: int = 0
    start_ns: int | None = None  # log time of the first and last message kept
    end_ns: int | None = None
    out_bytes: int = 0
    rewritten: bool = True  # False: the file was finalised and sound, and left as it was
    still_open: bool = False  # the input was being written (locked by a recorder): the output is a snapshot

    @property
    def torn_bytes(self) -> int:
        """Bytes at the end of the input that could not be read (a torn tail)."""
        return self.file_bytes - self.readable_bytes

    def summary(self) -> str:
        """One line: what was kept, and what was dropped."""
        where = self.path if self.out_path in ("", self.path) else f"{self.path} -> {self.out_path}"
        kept = f"{self.messages} messages on {self.channels} channel{'' if self.channels == 1 else 's'}"
        if self.start_ns is not None and self.end_ns is not None:
            start = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(self.start_ns // 1_000_000_000))
            kept += f", {(self.end_ns - self.start_ns) / 1e9:.3f} s of log time from {start} UTC"
        if not self.rewritten:
            return f"{where}: finalised and intact, left as it was ({kept})"
        dropped = [f"{self.torn_bytes} bytes dropped from a torn tail"]
        if self.skipped_chunks:
            dropped.append(f"{self.skipped_chunks} corrupt chunks ({self.skipped_bytes} bytes) skipped")
        if self.still_open:
            dropped.append("the input is still being written: a snapshot")
        return f"recovered {where}: kept {kept}; {'; '.join(dropped)}"


def recover(path: str | os.PathLike[str], out_path: str | os.PathLike[str] | None = None) -> RecoveryReport:
    """Rewrite every readable message of path (truncated or not) into a finalised MCAP file.

    out_path: where (None, or path itself: in place). The output is written under a
    temporary name beside it (``<name>.recovering``), synced and renamed over out_path,
    so out_path is either complete or untouched. In place, a file that is finalised and
    sound is left as it is (``rewritten`` False), and a file a running recorder holds
    (its lock) is refused. Schemas, channels (with their metadata), message times and
    sequence numbers, the header's profile, attachments and metadata records are kept;
    chunks are zstd; the file is finished as the recorder finishes its own files (the
    same Metadata records). Returns the report of the pass; RecordingError for an input
    that is not an MCAP file and for an output that cannot be written.
    """
    from .writer import _McapFile

    recording = McapRecording(path)
    src = Path(path).resolve()
    dst = src if out_path is None else Path(out_path).resolve()
    in_place = dst == src
    report = RecoveryReport(str(path), out_path=str(path) if out_path is None else str(out_path))
    try:
        held = open(src, "rb")  # noqa: SIM115 - closed in the finally below, after the rename
    except OSError as err:
        raise RecordingError(f"cannot be read: {err.strerror or err}", path) from None
    try:
        if _held_by_a_writer(held.fileno(), exclusive=in_place):
            if in_place:
                raise RecordingError("is open in a running recorder (it holds the file's lock); stop that "
                                     "recorder first, or recover into another file with --out", path)
            report.still_open = True
        if in_place and is_finalised(src):
            scan = recording.scan()
            if scan.report.complete:
                report.rewritten = False
                report.messages = sum(scan.message_counts.values())
                report.channels = len(scan.channels)
                report.start_ns, report.end_ns = scan.start_ns, scan.end_ns
                for name in ("file_bytes", "readable_bytes", "finalised", "chunks", "latched_copies"):
                    setattr(report, name, getattr(scan.report, name))
                report.out_bytes = report.file_bytes
                return report
        _rewrite(recording, dst, report, _McapFile)
    finally:
        held.close()
    return report


def _rewrite(recording: McapRecording, dst: Path, report: RecoveryReport, file_class: Any) -> None:
    """Copy what is readable into dst through a temporary file (see recover)."""
    tmp = dst.with_name(dst.name + ".recovering")
    schemas: dict[int, Schema] = {}
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    topics: dict[int, str] = {}
    copies: dict[str, int] = {}  # as in McapRecording.iter_raw
    out = None

    def start(profile: str, library: str) -> Any:
        with_note = library if library.endswith(RECOVERED_BY) else f"{library} {RECOVERED_BY}".strip()
        try:
            tmp.unlink()  # the leftover of a recovery that was itself interrupted
        except FileNotFoundError:
            pass
        f = file_class(tmp, "zstd", profile=profile, library=with_note)
        f.name = dst.name  # what its metadata calls it once renamed
        return f

    try:
        for record in recording.records(report):
            if isinstance(record, Header):
                out = out or start(record.profile, record.library)
                continue
            out = out or start("ros2", "")
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                sid = 0
                if record.schema_id in schemas:
                    if record.schema_id not in schema_ids:
                        s = schemas[record.schema_id]
                        schema_ids[record.schema_id] = out.add_schema(s.name, s.data, s.encoding)
                    sid = schema_ids[record.schema_id]
                channel_ids[record.id] = out.add_channel(record.topic, sid, dict(record.metadata),
                                                         record.message_encoding)
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                cid = channel_ids.get(record.channel_id)
                if cid is None:
                    continue
                copy = bool(copies) and copies.pop(topics[record.channel_id], None) == record.sequence
                report.latched_copies += copy
                out.add_message(cid, record.sequence, record.log_time, record.publish_time, record.data, copy)
                report.messages += 1
                report.start_ns = record.log_time if report.start_ns is None else min(report.start_ns,
                                                                                      record.log_time)
                report.end_ns = record.log_time if report.end_ns is None else max(report.end_ns, record.log_time)
                if out.pending_bytes >= RECOVER_CHUNK_SIZE:
                    out.flush_chunk()
            elif isinstance(record, Attachment):
                out.add_attachment(record.create_time, record.log_time, record.name, record.media_type,
                                   record.data)
            elif isinstance(record, Metadata) and record.name not in {n for n, _ in out.closing_metadata()}:
                # the closing records are written anew by finish(), from what this file holds
                out.add_metadata(record.name, dict(record.metadata))
                if record.name == LATCHED_COPIES:
                    copies.update((t, int(n)) for t, n in record.metadata.items() if n.isdigit())
        out = out or start("ros2", "")
        report.channels = len(out.channels)
        out.finish(sync=True)
        report.out_bytes = out.size
        os.replace(tmp, dst)
    except OSError as err:
        if out is not None:
            out.abort()
        try:
            tmp.unlink()
        except OSError:
            pass
        raise RecordingError(f"cannot write the recovered file {str(dst)!r}: {err.strerror or err}",
                             recording.path) from None


def unfinished_files(directory: str | os.PathLike[str], prefix: str,
                     min_age_s: float = RECOVER_MIN_AGE_S) -> list[Path]:
    """The ``<prefix>_*.mcap`` files of directory that have no footer, are held by no running recorder
    (its lock) and have not changed for min_age_s; in name order."""
    found = []
    now = time.time()
    for candidate in sorted(Path(directory).glob(f"{prefix}_*.mcap")):
        try:
            st = candidate.stat()
        except OSError:
            continue
        if not candidate.is_file() or is_finalised(candidate) or now - st.st_mtime < min_age_s:
            continue
        try:
            with open(candidate, "rb") as f:
                if _held_by_a_writer(f.fileno(), exclusive=True):
                    continue
        except OSError:
            continue
        found.append(candidate)
    return found


def recover_unfinished(directory: str | os.PathLike[str], prefix: str,
                       min_age_s: float = RECOVER_MIN_AGE_S) -> list[RecoveryReport | RecordingError]:
    """Recover, in place, every file :func:`unfinished_files` finds; a report or the error for each, in order."""
    results: list[RecoveryReport | RecordingError] = []
    for path in unfinished_files(directory, prefix, min_age_s):
        try:
            results.append(recover(path))
        except RecordingError as err:
            results.append(err)
    return results


__all__ = ["ChannelInfo", "McapRecording", "ReadReport", "RecordedMessage", "RecordingError", "RecoveryReport",
           "Scan", "is_finalised", "message_type", "read_messages", "recover", "recover_unfinished",
           "unfinished_files"]
