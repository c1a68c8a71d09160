"""A recording cut off mid-write (a robot lost power): an MCAP file without its summary section
and footer, read up to its last complete chunk.

rosbags opens an MCAP through its summary (the index at the file's end), which a cut file
lacks. The ``mcap`` library's :class:`~mcap.stream_reader.StreamReader` needs none: it reads the
records from the start, each chunk whole and its CRC checked, and the first incomplete record
ends the recording. :class:`CutMcapReader` offers what :mod:`msdpn_data.ros.bag` uses of
rosbags' ``AnyReader`` (``topics``, ``connections``, ``messages``, ``deserialize``), so the
index pass and the streaming pass read a cut file as they read any other bag, and stop at the
same message. Messages come in file order (a recorder writes them as they arrive).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The magic an MCAP file starts and, once closed, ends with.
MAGIC = b"\x89MCAP0\r\n"


def is_cut(path: Path) -> bool:
    """Whether ``path`` is an MCAP file that does not end with the closing magic: cut off
    before its footer was written."""
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            return False  # not MCAP: rosbags says what it is
        size = f.seek(0, 2)
        if size < 2 * len(MAGIC):
            return True
        f.seek(size - len(MAGIC))
        return f.read() != MAGIC


def cut_files(path: Path) -> tuple[Path, ...] | None:
    """The MCAP files of the recording at ``path`` (a bare ``.mcap`` file, or a ROS 2 bag
    folder's storage files, in their order) when one of them is cut, else ``None``."""
    if path.is_file():
        files = (path,) if path.suffix == ".mcap" else ()
    else:
        import yaml

        try:
            info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            files = tuple(path / p for p in info["relative_file_paths"] if str(p).endswith(".mcap"))
        except (OSError, yaml.YAMLError, KeyError, TypeError):
            return None  # rosbags says what is wrong with the folder
    return files if any(f.is_file() and is_cut(f) for f in files) else None


@dataclass(frozen=True)
class Connection:
    """A channel of the recording, as rosbags' connections are read here.

    Attributes:
        id: the MCAP channel id.
        topic: its topic.
        msgtype: its message type (``sensor_msgs/msg/Image``).
    """

    id: int
    topic: str
    msgtype: str


class CutMcapReader:
    """The complete messages of cut MCAP files, read as rosbags' ``AnyReader`` reads a bag; ROS 2
    (CDR) messages, deserialised with rosbags' latest ROS 2 types.

    Args:
        files: the recording's MCAP files, in order; reading ends at the first incomplete record.

    Attributes:
        message_count: the complete messages (after :meth:`open`).
        connections: one per channel seen.
        topics: topic -> its (first) connection.
    """

    def __init__(self, files: Iterable[Path]) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.files = tuple(files)
        self.typestore = get_typestore(Stores.LATEST)
        self.message_count = 0
        self.connections: list[Connection] = []
        self.topics: dict[str, Connection] = {}

    def open(self) -> None:
        """Read the files once: their channels and how many messages are complete."""
        self.message_count = sum(1 for _ in self._messages())
        for conn in self._channels.values():
            self.topics.setdefault(conn.topic, conn)
        self.connections = list(self._channels.values())

    def _messages(self) -> Iterator[tuple[Connection, int, bytes]]:
        """``(connection, log time ns, raw)`` of every complete message, in file order."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, str] = {}
        self._channels: dict[int, Connection] = {}
        for path in self.files:
            with open(path, "rb") as f:
                records = StreamReader(f, validate_crcs=True).records
                while True:
                    try:
                        record = next(records, None)
                    except (McapError, ValueError, EOFError, struct.error):  # the cut, or a chunk cut open
                        return
                    if record is None:
                        break
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        self._channels[record.id] = Connection(record.id, record.topic,
                                                               schemas.get(record.schema_id, ""))
                    elif isinstance(record, Message) and record.channel_id in self._channels:
                        yield self._channels[record.channel_id], record.log_time, record.data

    def messages(self, connections: Iterable[Connection] = ()) -> Iterator[tuple[Connection, int, bytes]]:
        """The complete messages of ``connections`` (all where none are given), in file order.

        Args:
            connections: the connections to read.
        """
        wanted = {c.id for c in connections} or None
        for conn, t, raw in self._messages():
            if wanted is None or conn.id in wanted:
                yield conn, t, raw

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """A message of ``msgtype`` from its CDR bytes.

        Args:
            raw: the serialised message.
            msgtype: its type.
        """
        return self.typestore.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        """Nothing is held open between reads."""
