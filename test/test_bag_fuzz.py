"""Fuzz of the bag reader and the report's bag loading on mutated MCAP files, bounded in time.

A small bag of the default scenario's topics (several zstd chunks) is mutated by bit flips,
truncation, chunk corruption, zeroed and duplicated ranges. The mutations are seeded, but the
bag they mutate is not the same bytes from run to run (rclpy's CDR serializer leaves its
alignment padding uninitialised, and the run record holds its creation time), so a failure
names the mutant's file, which it leaves in place, as well as its case number
(SEALAB_FUZZ_SECONDS and SEALAB_FUZZ_SEED run a longer or another hunt).

Each mutant must be read or refused with InputError, by open_bag (strict and allow_truncated),
by every topic's columns and decoded messages, and by what `sealab report` runs
(report.load_run; and report.main, the command itself, on refused mutants: it must answer 2
with one error line, never a traceback). A case that takes longer than CASE_TIMEOUT is a hang.
"""
import math
import os
import random
import signal
import time

from mcap.reader import make_reader
import numpy as np
import pytest

from sealab_ros import report
from sealab_ros.bag.reader import open_bag
from sealab_ros.bag.writer import BagWriter
from sealab_ros.core.errors import InputError
from sealab_ros.core.scenario import load_scenario
from sealab_ros.nodes import topics

FUZZ_SECONDS = float(os.environ.get('SEALAB_FUZZ_SECONDS', '12'))
CASE_TIMEOUT = 10.0      # s for one mutant through every reader
REPORT_CASES = 10        # report.main on this many refused mutants
SEED = int(os.environ.get('SEALAB_FUZZ_SEED', '9'))
DURATION = 2.0           # s of synthetic run at 50 Hz
NS = 1_000_000_000


def write_small_bag(path):
    """The cabin truth, suspension, commands and a diagnostics message, ~800 messages."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    scenario = load_scenario('default')
    with open(scenario.source, encoding='utf-8') as handle:
        text = handle.read()
    model = scenario.model()
    with BagWriter(path, run_info={'scenario': text, 'seed': 1}, chunk_size=4096) as bag:
        for k in range(int(DURATION * 50)):
            t = k / 50.0
            stamp = topics.to_stamp(t)
            for body in (b.name for b in model.spec.bodies):
                odom = Odometry()
                odom.header.stamp = stamp
                odom.header.frame_id = 'world'
                odom.child_frame_id = body
                odom.pose.pose.position.z = 0.05 * math.sin(2 * math.pi * 0.8 * t)
                odom.pose.pose.orientation.w = 1.0
                bag.write_message(f'/plant/{body}/odom', odom, int(t * NS))
                accel = AccelStamped()
                accel.header.stamp = stamp
                accel.accel.linear.z = math.sin(2 * math.pi * 0.8 * t)
                bag.write_message(f'/plant/{body}/accel', accel, int(t * NS))
            bag.write_message('/plant/suspension', topics.joint_state(
                stamp, model.suspension_names, position=[0.01, -0.01], velocity=[0.0, 0.0],
                effort=[200.0, 210.0]), int(t * NS))
            bag.write_message('/damper/command', topics.joint_state(
                stamp, model.suspension_names, effort=[294.0, 294.0]), int(t * NS))
        diag = DiagnosticArray()
        diag.status = [DiagnosticStatus(name='vessel_plant: counters', values=[
            KeyValue(key='end_stop_hits', value='3')])]
        bag.write_message('/diagnostics', diag, int(DURATION * NS))
    return path


def chunk_ranges(path):
    with open(path, 'rb') as handle:
        summary = make_reader(handle).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def mutate(data, chunks, rng):
    """One seeded mutation of the file's bytes and a name for it."""
    data = bytearray(data)
    kind = rng.choice(['bitflip', 'bitflip', 'truncate', 'chunk', 'chunk', 'zero', 'duplicate',
                       'length'])
    if kind == 'bitflip':
        for _ in range(rng.randint(1, 8)):
            at = rng.randrange(len(data))
            data[at] ^= 1 << rng.randrange(8)
    elif kind == 'truncate':
        data = data[:rng.randrange(len(data))]
    elif kind == 'chunk':   # bytes inside one chunk record: header, index or compressed data
        start, length = rng.choice(chunks)
        for _ in range(rng.randint(1, 16)):
            data[start + rng.randrange(length)] = rng.randrange(256)
    elif kind == 'zero':
        at = rng.randrange(len(data))
        data[at:at + rng.randint(1, 512)] = bytes(min(512, len(data) - at))[:len(
            data[at:at + rng.randint(1, 512)])]
    elif kind == 'duplicate':
        at = rng.randrange(len(data))
        piece = data[at:at + rng.randint(1, 256)]
        insert = rng.randrange(len(data))
        data[insert:insert] = piece
    else:   # a record length field (uint64 after the opcode) made huge or small
        start, _ = rng.choice(chunks)
        data[start + 1:start + 9] = rng.choice([2 ** 63, 2 ** 40, 0, 1, 2 ** 64 - 1]).to_bytes(
            8, 'little')
    return bytes(data), kind


class CaseTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise CaseTimeout()


def read_everything(path):
    """Every way the package reads a bag; InputError from any of them is a clear refusal."""
    outcomes = []
    for allow_truncated in (False, True):
        try:
            bag = open_bag(path, allow_truncated=allow_truncated)
            for topic in bag.topics:
                try:
                    columns = bag.columns(topic)
                    assert all(isinstance(v, np.ndarray) for v in columns.values())
                except InputError:
                    pass
            try:
                for _ in bag.messages():
                    pass
            except InputError:
                pass
            outcomes.append('read')
        except InputError:
            outcomes.append('refused')
    try:
        report.load_run(path)
        outcomes.append('loaded')
    except InputError:
        outcomes.append('refused')
    return outcomes


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    path = str(tmp_path_factory.mktemp('fuzz') / 'small.mcap')
    write_small_bag(path)
    return path


def test_the_unmutated_bag_reads(small_bag):
    assert len(chunk_ranges(small_bag)) >= 5
    assert read_everything(small_bag) == ['read', 'read', 'loaded']


def test_mutated_bags_are_read_or_refused_clearly(small_bag, tmp_path, capsys):
    with open(small_bag, 'rb') as handle:
        original = handle.read()
    chunks = chunk_ranges(small_bag)
    rng = random.Random(SEED)
    previous = signal.signal(signal.SIGALRM, _alarm)
    tally = {}
    reports = 0
    deadline = time.monotonic() + FUZZ_SECONDS
    case = 0
    try:
        while time.monotonic() < deadline:
            case += 1
            data, kind = mutate(original, chunks, rng)
            path = str(tmp_path / f'case{case}.mcap')
            with open(path, 'wb') as handle:
                handle.write(data)
            signal.setitimer(signal.ITIMER_REAL, CASE_TIMEOUT)
            try:
                outcomes = read_everything(path)
                if outcomes[-1] == 'refused' and reports < REPORT_CASES:
                    reports += 1
                    capsys.readouterr()
                    code = report.main([path, '--out', str(tmp_path / f'report{case}')])
                    err = capsys.readouterr().err
                    assert code == 2 and 'sealab report: error: ' in err, (code, err)
                    assert 'Traceback' not in err
            except CaseTimeout:
                pytest.fail(f'case {case} ({kind}, seed {SEED}, kept as {path}) hung for '
                            f'{CASE_TIMEOUT} s')
            except Exception as error:   # noqa: BLE001 - the point: nothing else may escape
                raise AssertionError(f'case {case} ({kind}, seed {SEED}, kept as {path}): '
                                     f'{type(error).__name__}: {error}') from error
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            os.unlink(path)
            key = (kind, '/'.join(outcomes))
            tally[key] = tally.get(key, 0) + 1
    finally:
        signal.signal(signal.SIGALRM, previous)
    with capsys.disabled():
        print(f'\n{case} mutants in {FUZZ_SECONDS:g} s:')
        for (kind, outcome), n in sorted(tally.items()):
            print(f'  {kind:10s} {outcome:25s} {n}')
    assert case >= 20
    refused = sum(n for (kind, outcome), n in tally.items() if 'refused' in outcome)
    assert refused > 0    # the mutations do reach the checks


def test_chunk_with_a_wrong_crc_is_refused(small_bag, tmp_path):
    # Chunk record: opcode (1), length (8), start and end time (8 + 8), uncompressed size (8),
    # then the CRC-32 of the uncompressed records (4). A wrong CRC is damage, even where the
    # records still decompress and parse.
    start, _ = chunk_ranges(small_bag)[2]
    data = bytearray(open(small_bag, 'rb').read())
    data[start + 33] ^= 0x01
    damaged = tmp_path / 'crc.mcap'
    damaged.write_bytes(bytes(data))
    bag = open_bag(str(damaged))
    with pytest.raises(InputError, match='crc|CRC'):
        for _ in bag.raw_messages():
            pass


def damage_schema_text(small_bag, path, marker, offset, byte):
    """A copy of the small bag with ``byte`` written ``offset`` bytes after every copy of
    ``marker`` (a schema's text: in the data section and in the summary)."""
    data = bytearray(open(small_bag, 'rb').read())
    where = [i for i in range(len(data)) if data.startswith(marker, i)]
    assert where, f'the small bag has {marker!r} in plain text'
    for i in where:
        data[i + offset] = byte
    path.write_bytes(bytes(data))
    return str(path)


def test_a_schema_that_is_not_utf8_is_refused_by_every_reader(small_bag, tmp_path):
    """A flipped bit in a schema's text (the summary's copy, as a fuzz case once hit) makes it
    undecodable UTF-8: the report's fast column reader refuses it as the bag reader does,
    with no UnicodeDecodeError escaping."""
    damaged = damage_schema_text(small_bag, tmp_path / 'schema.mcap',
                                 b'# This message is used to send diagnostic information', 2,
                                 0xbd)
    with pytest.raises(InputError, match='schema'):
        report.load_run(damaged)
    with pytest.raises(InputError, match='schema'):
        open_bag(damaged).decoder('/diagnostics')


def test_a_schema_that_lacks_a_field_the_report_reads_is_refused(small_bag, tmp_path):
    """A flipped bit in a field's name (pose.pose.position.z read as .q, as a fuzz case hit)
    leaves a schema that parses and decodes under the right type name: the report names the
    topic and the field instead of a KeyError."""
    damaged = damage_schema_text(small_bag, tmp_path / 'field.mcap',
                                 b'float64 y\nfloat64 z\n', len('float64 y\nfloat64 '), ord('q'))
    bag = open_bag(damaged)
    odom = bag.columns('/plant/platform/odom')
    assert 'pose.pose.position.q' in odom and 'pose.pose.position.z' not in odom
    with pytest.raises(InputError, match=r'/plant/\w+/odom field.*pose\.pose\.position\.z'):
        report.load_run(damaged)
