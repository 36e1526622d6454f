"""Open an MCAP bag and turn its topics into numpy columns (and pandas DataFrames if installed).

>>> bag = open_bag('run.mcap')                         # doctest: +SKIP
>>> imu = bag.columns('/imu/data')                      # doctest: +SKIP
>>> imu['stamp'], imu['linear_acceleration.z']          # doctest: +SKIP

Refused, with :class:`sealab_ros.core.errors.InputError` naming the file and what is wrong: a
missing, empty or non-MCAP file, a file cut inside its header, a profile other than ``ros2``, a
topic that is not in the bag, and a file cut short (no footer) unless ``allow_truncated=True``:
then the complete records before the cut are read and :attr:`Bag.recovery` says what was lost.
"""
import array
import io
import os
import struct
from dataclasses import dataclass, field

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from sealab_ros.bag.writer import (MESSAGE_ENCODING, PROFILE, ROSBAG2_METADATA_KEY,
                                   ROSBAG2_METADATA_NAME, RUN_METADATA_NAME, SCHEMA_ENCODING)
from sealab_ros.core.errors import InputError

MAGIC = b'\x89MCAP0\r\n'
RECORD_PREFIX = 9          # opcode (1 byte) + record length (uint64)
FOOTER_RECORD = RECORD_PREFIX + 20
_NS = 1e-9


@dataclass
class TopicInfo:
    """One topic of a bag: its type, how many messages were read or counted, its channel data."""

    name: str
    msgtype: str
    count: int
    message_encoding: str
    schema_encoding: str
    offered_qos_profiles: str = ''
    type_hash: str = ''


class Columns(dict):
    """``{column name: numpy array}`` with the names of fields that could not be columns.

    ``skipped`` lists fields left out: strings, arrays of messages and sequences whose length
    changes from message to message.
    """

    def __init__(self, *args, skipped=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.skipped = list(skipped)


@dataclass
class _Scan:
    """What a linear scan of a file found before its end or its first incomplete record."""

    header: Header = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    metadata: list = field(default_factory=list)
    chunks: int = 0
    limit: int = 0
    complete: bool = False
    problem: str = ''


def _refuse(path, what, value, allowed):
    raise InputError(path, what, value, allowed)


# What the mcap library and the decompressors raise on bytes that are not what the summary
# says (a flipped bit, an overwritten chunk): a damaged file, to be refused by name.
try:
    from zstandard import ZstdError as _ZstdError
except ImportError:  # pragma: no cover - zstandard comes with mcap's zstd support
    _ZstdError = McapError
_DAMAGE = (McapError, _ZstdError, OverflowError, struct.error, EOFError, KeyError, IndexError,
           ValueError, MemoryError, UnicodeDecodeError, OSError)


def _refuse_damaged(path, error):
    raise InputError(path, 'contents', f'{type(error).__name__}: {error}'[:200],
                     'the file is damaged: a record does not match its summary or cannot be '
                     'decompressed') from None


class Bag:
    """An opened MCAP bag. Use :func:`open_bag` to make one."""

    def __init__(self, path, *, allow_truncated=False):
        self.path = os.fspath(path)
        self._check_file()
        self.truncated = False
        self.recovery = None
        complete = self._looks_complete()
        summary = None
        if complete:
            summary = self._read_summary()
        if summary is None:
            scan = self._scan()
            if not scan.complete:
                self.truncated = True
                self.recovery = (
                    f'{self.path}: file is truncated ({scan.problem}); read the first '
                    f'{scan.limit} of {self._size} bytes: {scan.chunks} complete chunk(s), '
                    f'{sum(scan.counts.values())} message(s); anything after is lost')
                if not allow_truncated:
                    _refuse(self.path, 'end of file', f'{self._size} bytes',
                            f'file is truncated ({scan.problem}; {scan.chunks} complete chunks, '
                            f'{sum(scan.counts.values())} messages readable): to read the '
                            'readable part, allow truncation (sealab report '
                            '--allow-truncated, bag_player allow_truncated:=true, '
                            'open_bag(allow_truncated=True))')
            self._limit = scan.limit
            self.header = scan.header
            self._schemas, self._channels = scan.schemas, scan.channels
            counts = scan.counts
            self.metadata = {m.name: dict(m.metadata) for m in scan.metadata}
            self.chunk_count = scan.chunks
        else:
            self._limit = None
            self.header = summary['header']
            self._schemas, self._channels = summary['schemas'], summary['channels']
            counts = summary['counts']
            self.metadata = summary['metadata']
            self.chunk_count = summary['chunks']
        if self.header.profile != PROFILE:
            _refuse(self.path, 'profile', self.header.profile,
                    f"must be '{PROFILE}' (a ROS 2 bag); this MCAP file is not")
        self.library = self.header.library
        self.topics = {}
        for channel in self._channels.values():
            schema = self._schemas.get(channel.schema_id)
            metadata = dict(channel.metadata)
            self.topics[channel.topic] = TopicInfo(
                name=channel.topic, msgtype=schema.name if schema else '',
                count=counts.get(channel.id, 0), message_encoding=channel.message_encoding,
                schema_encoding=schema.encoding if schema else '',
                offered_qos_profiles=metadata.get('offered_qos_profiles', ''),
                type_hash=metadata.get('topic_type_hash', ''))

    # -- opening ---------------------------------------------------------------------------

    def _check_file(self):
        if not os.path.exists(self.path):
            _refuse(self.path, 'file', self.path, 'does not exist')
        if not os.path.isfile(self.path):
            _refuse(self.path, 'file', self.path, 'is not a regular file')
        self._size = os.path.getsize(self.path)
        if self._size == 0:
            _refuse(self.path, 'size', 0, 'file is empty: not an MCAP bag')
        with open(self.path, 'rb') as f:
            start = f.read(len(MAGIC))
        if start != MAGIC:
            if MAGIC.startswith(start):
                _refuse(self.path, 'size', self._size,
                        'file is truncated inside the MCAP magic bytes')
            _refuse(self.path, 'magic', start,
                    f'not an MCAP file (an MCAP file starts with {MAGIC!r})')

    def _looks_complete(self):
        if self._size < 2 * len(MAGIC) + FOOTER_RECORD:
            return False
        with open(self.path, 'rb') as f:
            f.seek(self._size - len(MAGIC) - FOOTER_RECORD)
            tail = f.read()
        opcode, length = struct.unpack_from('<BQ', tail)
        return tail[-len(MAGIC):] == MAGIC and opcode == Opcode.FOOTER and length == 20

    def _read_summary(self):
        """Return the summary of a complete file, or None if it has none (then it is scanned)."""
        try:
            with open(self.path, 'rb') as f:
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or summary.statistics is None or not summary.chunk_indexes:
                    return None
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except (FileNotFoundError, PermissionError, IsADirectoryError):
            raise
        except _DAMAGE as exc:  # a flipped offset makes mcap seek before the start: OSError
            _refuse(self.path, 'summary', type(exc).__name__, f'cannot be read: {exc}')
        return {
            'header': header, 'schemas': dict(summary.schemas),
            'channels': dict(summary.channels),
            'counts': dict(summary.statistics.channel_message_counts),
            'metadata': metadata, 'chunks': len(summary.chunk_indexes),
        }

    def _scan(self):
        """Read the file record by record, stopping at its end or first incomplete record."""
        scan = _Scan(limit=len(MAGIC))
        for offset, record in self._records(scan):
            if isinstance(record, Message):
                scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
        if scan.header is None:
            _refuse(self.path, 'header', f'{self._size} bytes',
                    'file is truncated inside the MCAP header record')
        return scan

    def _records(self, scan=None, limit=None):
        """Yield ``(offset, record)`` in file order, chunks broken up into their records.

        With ``scan``, fills it in (schemas, channels, metadata, limit, problem). With ``limit``,
        reads only up to that offset (the readable part found by an earlier scan).
        """
        end = self._size if limit is None else limit
        with open(self.path, 'rb') as f:
            f.seek(len(MAGIC))
            offset = len(MAGIC)
            while True:
                if offset + RECORD_PREFIX > end:
                    if scan is not None:
                        scan.problem = (f'ends inside a record prefix at byte {offset}'
                                        if offset < end else 'ends without a footer')
                    return
                opcode, length = struct.unpack('<BQ', f.read(RECORD_PREFIX))
                body_end = offset + RECORD_PREFIX + length
                if body_end > end:
                    if scan is not None:
                        name = _opcode_name(opcode)
                        scan.problem = (f'ends inside a {name} record at byte {offset} '
                                        f'({end - offset - RECORD_PREFIX} of {length} bytes)')
                    return
                body = f.read(length)
                try:
                    records = self._parse(opcode, body, length, scan)
                except Exception as exc:  # a damaged record: stop before it
                    if scan is not None:
                        scan.problem = (f'{_opcode_name(opcode)} record at byte {offset} is '
                                        f'damaged ({type(exc).__name__}: {exc})')
                    return
                offset = body_end
                if scan is not None:
                    scan.limit = offset
                for record in records:
                    yield offset, record
                    if isinstance(record, Footer):
                        if scan is not None:
                            scan.complete = True
                        return

    def _parse(self, opcode, body, length, scan):
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.HEADER:
            header = Header.read(stream)
            if scan is not None:
                scan.header = header
            return [header]
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            records = breakup_chunk(chunk, validate_crc=True)
            if scan is not None:
                scan.chunks += 1
        elif opcode == Opcode.MESSAGE:
            records = [Message.read(stream, length)]
        elif opcode == Opcode.SCHEMA:
            records = [Schema.read(stream)]
        elif opcode == Opcode.CHANNEL:
            records = [Channel.read(stream)]
        elif opcode == Opcode.METADATA:
            records = [Metadata.read(stream)]
        elif opcode == Opcode.DATA_END:
            records = [DataEnd.read(stream)]
        elif opcode == Opcode.FOOTER:
            records = [Footer.read(stream)]
        else:
            return []
        if scan is not None:
            for record in records:
                if isinstance(record, Schema):
                    scan.schemas[record.id] = record
                elif isinstance(record, Channel):
                    scan.channels[record.id] = record
                elif isinstance(record, Metadata):
                    scan.metadata.append(record)
        return records

    # -- queries ---------------------------------------------------------------------------

    @property
    def message_count(self):
        """Messages in the bag (in its readable part, for a truncated file)."""
        return sum(t.count for t in self.topics.values())

    @property
    def complete(self):
        """True if the file ends with its footer (it was closed properly)."""
        return not self.truncated

    def rosbag2_metadata(self):
        """Return the parsed ``rosbag2`` bag metadata record, or None if it is absent."""
        record = self.metadata.get(ROSBAG2_METADATA_NAME)
        if not record or ROSBAG2_METADATA_KEY not in record:
            return None
        return yaml.safe_load(record[ROSBAG2_METADATA_KEY])

    @property
    def run_info(self):
        """The ``sealab_ros`` run information record (strings), or {} if absent."""
        return dict(self.metadata.get(RUN_METADATA_NAME, {}))

    def require_topics(self, topics):
        """Raise InputError unless every topic is in the bag; return them as a list."""
        if isinstance(topics, str):
            topics = [topics]
        topics = list(topics)
        for topic in topics:
            if topic not in self.topics:
                present = ', '.join(sorted(self.topics)) or 'none'
                _refuse(self.path, 'topic', topic, f'is not in the bag (topics: {present})')
            info = self.topics[topic]
            if info.message_encoding != MESSAGE_ENCODING or info.schema_encoding != \
                    SCHEMA_ENCODING:
                _refuse(self.path, f'topic {topic} encoding',
                        f'{info.message_encoding}/{info.schema_encoding}',
                        f'must be {MESSAGE_ENCODING} messages with {SCHEMA_ENCODING} schemas')
        return topics

    def raw_messages(self, topics=None):
        """Yield ``(topic, log_time_ns, publish_time_ns, cdr_bytes)``.

        A complete bag yields in log-time order; the readable part of a truncated bag yields in
        file order (the order a recorder wrote them).
        """
        wanted = None if topics is None else set(self.require_topics(topics))
        if self._limit is None:
            with open(self.path, 'rb') as f:
                # Chunk CRCs checked: a flipped bit in compressed data can still decompress.
                reader = make_reader(f, validate_crcs=True)
                messages = reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted))
                while True:
                    try:
                        _, channel, message = next(messages)
                    except StopIteration:
                        break
                    except InputError:
                        raise
                    except _DAMAGE as error:
                        _refuse_damaged(self.path, error)
                    yield channel.topic, message.log_time, message.publish_time, message.data
            return
        for _, record in self._records(limit=self._limit):
            if isinstance(record, Message):
                channel = self._channels.get(record.channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                yield channel.topic, record.log_time, record.publish_time, record.data

    def channel_schema(self, topic):
        """(channel, schema or None) of ``topic``, the records as the file holds them."""
        channel = next(c for c in self._channels.values() if c.topic == topic)
        return channel, self._schemas.get(channel.schema_id)

    def decoder(self, topic, factory=None):
        """The mcap_ros2 decoder of one topic's messages; a schema it cannot parse (a
        damaged one: bad UTF-8, a broken definition) or decode is refused."""
        if factory is None:
            from mcap_ros2.decoder import DecoderFactory
            factory = DecoderFactory()
        channel, schema = self.channel_schema(topic)
        try:
            decode = factory.decoder_for(channel.message_encoding, schema)
        except Exception as exc:  # noqa: BLE001 - mcap_ros2's parse errors of any kind
            _refuse(self.path, f'topic {topic} schema', channel.schema_id,
                    f'cannot be parsed ({type(exc).__name__}: {str(exc)[:100]})')
        if decode is None:
            _refuse(self.path, f'topic {topic} schema', channel.schema_id,
                    'cannot be decoded (needs a ros2msg schema and cdr messages)')
        return decode

    def messages(self, topics=None):
        """Yield ``(topic, log_time_ns, publish_time_ns, message)`` decoded with mcap_ros2."""
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()
        decoders = {}
        for topic, log_time, publish_time, data in self.raw_messages(topics):
            decode = decoders.get(topic)
            if decode is None:
                decode = decoders[topic] = self.decoder(topic, factory)
            try:
                msg = decode(data)
            except Exception as exc:
                _refuse(self.path, f'topic {topic} message at log time {log_time}',
                        f'{len(data)} bytes', f'cannot be decoded: {exc}')
            yield topic, log_time, publish_time, msg

    def columns(self, topic):
        """Return one topic's messages as :class:`Columns` of numpy arrays, in log-time order.

        Always present: ``log_time`` and ``publish_time`` (int64 ns) and ``stamp`` (float64 s:
        the header stamp if the type has a header, else the log time). Then one column per
        numeric leaf field, named by its dotted path (``twist.twist.linear.x``); fixed arrays and
        sequences of constant length are 2-D ``(n_messages, length)``.
        """
        self.require_topics([topic])
        log_times, publish_times, rows = [], [], []
        for _, log_time, publish_time, msg in self.messages([topic]):
            log_times.append(log_time)
            publish_times.append(publish_time)
            rows.append(_flatten(msg))
        try:
            log_array = np.asarray(log_times, dtype=np.int64)
            publish_array = np.asarray(publish_times, dtype=np.int64)
        except OverflowError:  # MCAP times are uint64; beyond 2^63 ns (year 2262) is damage
            _refuse(self.path, f'topic {topic} times', max(log_times + publish_times),
                    'must be below 2^63 ns: the file is damaged')
        order = np.argsort(log_array, kind='stable')
        out = Columns()
        out['log_time'] = log_array[order]
        out['publish_time'] = publish_array[order]
        rows = [rows[i] for i in order]
        skipped = set()
        keys = {}
        for row in rows:
            for key in row:
                keys.setdefault(key, None)
        for key in keys:
            values = [row.get(key, _MISSING) for row in rows]
            column = _column(values)
            if column is None:
                skipped.add(key)
            else:
                out[key] = column
        if 'header.stamp.sec' in out and 'header.stamp.nanosec' in out:
            out['stamp'] = out['header.stamp.sec'] + out['header.stamp.nanosec'] * _NS
        else:
            out['stamp'] = out['log_time'] * _NS
        out.skipped = sorted(skipped)
        return out

    def dataframe(self, topic):
        """Return :meth:`columns` as a pandas DataFrame (2-D columns become ``name[i]``)."""
        try:
            import pandas
        except ImportError:
            raise ImportError('pandas is not installed: use Bag.columns(), which returns '
                              'numpy arrays, or install pandas') from None
        data = {}
        for key, value in self.columns(topic).items():
            if value.ndim == 2:
                for i in range(value.shape[1]):
                    data[f'{key}[{i}]'] = value[:, i]
            else:
                data[key] = value
        return pandas.DataFrame(data)


_MISSING = object()


def _opcode_name(opcode):
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f'unknown (opcode {opcode})'


def _is_message(value):
    return hasattr(value, '__slots__') and hasattr(value, '_type')


def _flatten(msg, prefix='', out=None):
    """Return ``{dotted path: value}`` of a decoded message's leaves (messages recursed)."""
    out = {} if out is None else out
    for name in msg.__slots__:
        value = getattr(msg, name)
        key = prefix + name
        if _is_message(value):
            _flatten(value, key + '.', out)
        else:
            out[key] = value
    return out


def _numeric(value):
    return isinstance(value, (bool, int, float, np.number, np.bool_))


def _column(values):
    """Return a numpy column of per-message values, or None if they cannot be one."""
    if any(v is _MISSING for v in values):
        return None
    first = values[0] if values else None
    if _numeric(first):
        if not all(_numeric(v) for v in values):
            return None
        if all(isinstance(v, (bool, np.bool_)) for v in values):
            return np.asarray(values, dtype=bool)
        if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
            return np.asarray(values, dtype=np.int64)
        return np.asarray(values, dtype=np.float64)
    if isinstance(first, (list, tuple, array.array, bytes, bytearray, np.ndarray)):
        lengths = {len(v) for v in values}
        if len(lengths) != 1:
            return None
        if not all(_numeric(x) for v in values for x in v):
            return None
        width = lengths.pop()
        if width == 0:
            return np.zeros((len(values), 0))
        return np.asarray([list(v) for v in values], dtype=np.float64)
    return None


def open_bag(path, *, allow_truncated=False):
    """Open an MCAP bag; see :class:`Bag` and the module docstring for what is refused."""
    return Bag(path, allow_truncated=allow_truncated)


def read_columns(path, topics, *, allow_truncated=False):
    """Return ``{topic: Columns}`` for the given topics of one bag."""
    bag = open_bag(path, allow_truncated=allow_truncated)
    topics = bag.require_topics(topics)
    return {topic: bag.columns(topic) for topic in topics}


def read_dataframes(path, topics, *, allow_truncated=False):
    """Return ``{topic: pandas.DataFrame}`` for the given topics of one bag (needs pandas)."""
    bag = open_bag(path, allow_truncated=allow_truncated)
    topics = bag.require_topics(topics)
    return {topic: bag.dataframe(topic) for topic in topics}
