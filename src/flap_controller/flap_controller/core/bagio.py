"""Crash-safe rosbag2 MCAP writing (time-split files) and bag reading, with rosbags.

rosbags' MCAP writer keeps the current chunk (up to 1 MiB) in memory and writes the summary and
footer only on ``close()``; ``metadata.yaml`` also appears only then. A SIGKILLed writer thus
leaves a file without footer that no reader accepts. ``SplitBagWriter`` therefore writes one
rosbag2 bag directory made of several MCAP files, like ``ros2 bag record --max-bag-duration``:
every ``split_period_s`` the current file is closed (complete: chunks, index, footer) and moved
into the bag, and ``metadata.yaml`` is rewritten atomically (temp file + rename) to list every
closed file. After a SIGKILL the bag is readable by ``AnyReader`` up to the last closed file
(at most ``split_period_s`` of data lost; the unfinished file stays in a hidden ``.open_*``
directory and is ignored).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from flap_sim.bagtypes import make_typestore

__all__ = ['SplitBagWriter', 'bag_topics', 'make_typestore', 'read_messages']


def _yaml() -> YAML:
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    return yaml


class SplitBagWriter:
    """A rosbag2 MCAP bag written as time-split, individually complete files.

    Parameters
    ----------
    path : path
        Bag directory to create (must not exist, or be empty).
    typestore : Typestore
        Knows every recorded type (``make_typestore()``).
    split_period_s : float
        Close the current file after this many seconds (of ``clock``).
    """

    def __init__(self, path: str | Path, typestore: Typestore, split_period_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()):
            raise ValueError(f'output={str(self.path)!r} exists and is not empty')
        if not split_period_s > 0.0:
            raise ValueError(f'split_period_s must be > 0, got {split_period_s!r}')
        self.path.mkdir(parents=True, exist_ok=True)
        self.typestore = typestore
        self.split_period_s = float(split_period_s)
        self._clock = clock
        self._topics: dict[str, str] = {}
        self._writer: Writer | None = None
        self._conns: dict[str, Any] = {}
        self._opened_at = 0.0
        self._index = 0
        self._files: list[dict[str, Any]] = []
        self._counts: dict[str, int] = {}
        self._closed = False
        self._write_metadata()

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics and their types."""
        return dict(self._topics)

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register ``topic`` of ``msgtype`` (``pkg/msg/Name``); ValueError if unknown."""
        if topic in self._topics:
            return
        if msgtype not in self.typestore.fielddefs:
            raise ValueError(f'type {msgtype!r} of {topic} unknown to the typestore')
        self._topics[topic] = msgtype
        self._counts.setdefault(topic, 0)
        if self._writer is not None:
            self._add_connection(topic)

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one raw CDR message of a registered topic."""
        if self._closed:
            raise ValueError('bag already closed')
        if self._writer is not None and self._clock() - self._opened_at >= self.split_period_s:
            self.split()
        if self._writer is None:
            self._open_segment()
        assert self._writer is not None
        self._writer.write(self._conns[topic], int(timestamp_ns), data)

    def maybe_split(self) -> None:
        """Close the current file if it is older than ``split_period_s`` (call periodically)."""
        if self._writer is not None and self._clock() - self._opened_at >= self.split_period_s:
            self.split()

    def split(self) -> None:
        """Close the current file (if any) and publish it in metadata.yaml."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close()
        seg_dir = writer.path
        meta = _yaml().load((seg_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        name = f'{self.path.name}_{len(self._files)}.mcap'  # rosbag2 numbers files from 0
        (seg_dir / f'{seg_dir.name}.mcap').replace(self.path / name)
        shutil.rmtree(seg_dir, ignore_errors=True)
        if meta['message_count'] > 0:
            self._files.append({
                'path': name,
                'starting_time': meta['starting_time'],
                'duration': meta['duration'],
                'message_count': meta['message_count'],
            })
            for entry in meta['topics_with_message_count']:
                topic = entry['topic_metadata']['name']
                self._counts[topic] = self._counts.get(topic, 0) + entry['message_count']
            self._meta_template = meta
        else:
            (self.path / name).unlink(missing_ok=True)
        self._write_metadata()

    def close(self) -> None:
        """Close the last file and write the final metadata.yaml (idempotent)."""
        if self._closed:
            return
        self.split()
        self._closed = True

    def __enter__(self) -> SplitBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- internals
    def _open_segment(self) -> None:
        self._index += 1
        seg_dir = self.path / f'.open_{self._index}'
        if seg_dir.exists():
            shutil.rmtree(seg_dir)
        writer = Writer(seg_dir, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self._writer = writer
        self._conns = {}
        self._opened_at = self._clock()
        for topic in self._topics:
            self._add_connection(topic)

    def _add_connection(self, topic: str) -> None:
        assert self._writer is not None
        self._conns[topic] = self._writer.add_connection(
            topic, self._topics[topic], typestore=self.typestore)

    def _write_metadata(self) -> None:
        starts = [f['starting_time']['nanoseconds_since_epoch'] for f in self._files]
        ends = [f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                for f in self._files]
        start = min(starts) if starts else 0
        topics = []
        for topic, msgtype in self._topics.items():
            topics.append({
                'topic_metadata': {
                    'name': topic, 'type': msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': '',
                    'type_description_hash': self.typestore.hash_rihs01(msgtype),
                },
                'message_count': self._counts.get(topic, 0),
            })
        info = {
            'version': 8,
            'storage_identifier': 'mcap',
            'relative_file_paths': [f['path'] for f in self._files],
            'duration': {'nanoseconds': (max(ends) - start) if ends else 0},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f['message_count'] for f in self._files),
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'files': list(self._files),
            'custom_data': None,
            'ros_distro': 'jazzy',
        }
        text = StringIO()
        _yaml().dump({'rosbag2_bagfile_information': info}, text)
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text.getvalue(), encoding='utf-8')
        tmp.replace(self.path / 'metadata.yaml')


def read_messages(path: str | Path,
                  topics: tuple[str, ...] | None = None) -> Iterator[tuple[str, str, int, Any]]:
    """Yield ``(topic, msgtype, log_time_ns, message)`` from a bag (any rosbags-readable bag).

    Any read error - a bag that does not open, a damaged file, a message whose bytes do not
    decode as its type - raises a one-line ``ValueError`` naming the bag and, for a message,
    its topic and index on that topic (0-based, in log-time order).
    """
    path = Path(path)
    reader = _open(path)
    counts: dict[str, int] = {}
    where = 'before its first message'
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        messages = reader.messages(connections=conns)
        while True:
            try:
                item = next(messages, None)
            except Exception as err:  # noqa: BLE001 - damaged storage: any error type
                raise ValueError(f'bag {str(path)!r} is damaged {where}: '
                                 f'{_one_line(err)}') from None
            if item is None:
                return
            conn, t_ns, raw = item
            index = counts.get(conn.topic, 0)
            counts[conn.topic] = index + 1
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as err:  # noqa: BLE001 - truncated/garbled CDR: any error type
                raise ValueError(f'bag {str(path)!r}: message {index} on topic {conn.topic} '
                                 f'({conn.msgtype}, {len(raw)} bytes) does not decode: '
                                 f'{_one_line(err)}') from None
            where = f'after message {index} on topic {conn.topic}'
            yield conn.topic, conn.msgtype, t_ns, msg
    finally:
        reader.close()


def _open(path: Path) -> AnyReader:
    """An open reader of the bag at ``path``; a one-line ``ValueError`` when it does not exist
    or does not open."""
    if not path.exists():
        raise ValueError(f'bag {str(path)!r} does not exist')
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several error types
        raise ValueError(f'bag {str(path)!r} is not readable: {_one_line(err)}') from None
    return reader


def _one_line(err: BaseException) -> str:
    """``Type: message`` of an exception, on one line."""
    text = ' '.join(str(err).split())
    return f'{type(err).__name__}: {text}' if text else type(err).__name__


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> type of a bag (one-line ``ValueError`` if it does not open)."""
    reader = _open(Path(path))
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()
