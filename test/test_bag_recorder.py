"""bag_recorder node, MCAP writer and reader: real processes exchanging real topics.

Each DDS test has its own ROS_DOMAIN_ID (ros_test_utils.next_domain_id: inside
SEALAB_TEST_DOMAINS when set), localhost-only discovery and the UDPv4 transport (see
DESIGN.md); the recorder runs as a subprocess and every wait is bounded.
"""
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from ros_test_utils import (init_isolated_context, next_domain_id, ros_env,
                            small_receive_buffer_profile)
from sealab_ros.bag import msgdefs
from sealab_ros.bag.reader import open_bag
from sealab_ros.bag.writer import BagWriter
from sealab_ros.core.errors import InputError

pytestmark = [pytest.mark.ros]

WAIT = 20.0                 # s, upper bound of any wait for DDS
POLL = 0.05


# -- helpers -------------------------------------------------------------------------------------

def wait_for(condition, timeout=WAIT, what='condition'):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(POLL)
    raise AssertionError(f'timed out after {timeout:.0f} s waiting for {what}')


class Recorder:
    """The recorder as a subprocess in its own session (signals reach only it)."""

    def __init__(self, tmp_path, domain, output, topics=(), profile=None, **params):
        self.log = tmp_path / f'recorder-{output.stem}.log'
        args = [sys.executable, '-m', 'sealab_ros.nodes.bag_recorder', '--ros-args',
                '-p', f'output:={output}', '-p', 'discovery_period:=0.2']
        if topics:
            args += ['-p', f'topics:=[{",".join(topics)}]']
        for key, value in params.items():
            args += ['-p', f'{key}:={value}']
        self._log_file = open(self.log, 'w')
        env = ros_env(domain, log_dir=tmp_path)
        if profile is not None:        # a Fast DDS profile instead of ros_env's
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
        self.proc = subprocess.Popen(args, env=env,
                                     stdout=self._log_file, stderr=subprocess.STDOUT,
                                     start_new_session=True, cwd=str(tmp_path))

    def signal(self, signum, timeout=WAIT):
        self.proc.send_signal(signum)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'recorder did not exit within {timeout} s of signal {signum}')

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=WAIT)
        self._log_file.close()

    def text(self):
        self._log_file.flush()
        return self.log.read_text()


@pytest.fixture
def rclpy_context(monkeypatch):
    """A fresh rclpy context per test, on a domain of its own; yields a factory."""
    rclpy = pytest.importorskip('rclpy')
    made = []

    def make(domain):
        made.append(init_isolated_context(domain, monkeypatch))
        return made[-1]

    yield make
    for context in made:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def recorders():
    started = []
    yield started
    for recorder in started:
        recorder.close()


def make_node(context, name):
    from rclpy.node import Node
    return Node(name, context=context)


def wait_matched(publishers):
    for publisher in publishers:
        wait_for(lambda p=publisher: p.get_subscription_count() > 0,
                 what=f'the recorder to subscribe to {publisher.topic_name}')


def recorded_counts(path):
    """Message counts per topic of a bag being written (its readable part)."""
    if not path.exists() or path.stat().st_size == 0:
        return {}
    try:
        bag = open_bag(path, allow_truncated=True)
    except InputError:
        return {}
    return {name: info.count for name, info in bag.topics.items()}


def assert_same(expected, actual, where='msg'):
    """Field-by-field equality of an rclpy message and a decoded one (rosbags, mcap_ros2)."""
    for name in expected.get_fields_and_field_types():
        e, a = getattr(expected, name), getattr(actual, name)
        here = f'{where}.{name}'
        if hasattr(e, 'get_fields_and_field_types'):
            assert_same(e, a, here)
        elif isinstance(e, (str, bool, int, float)):
            assert e == a, f'{here}: {a!r} != {e!r}'
        else:
            e_items, a_items = list(e), list(a)
            assert len(e_items) == len(a_items), f'{here}: length {len(a_items)} != {len(e_items)}'
            if e_items and hasattr(e_items[0], 'get_fields_and_field_types'):
                for i, (ei, ai) in enumerate(zip(e_items, a_items)):
                    assert_same(ei, ai, f'{here}[{i}]')
            else:
                assert np.array_equal(np.asarray(e_items), np.asarray(a_items)), here


# -- the messages published --------------------------------------------------------------------

TOPICS = {
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/plant/joints': 'sensor_msgs/msg/JointState',
    '/plant/odom': 'nav_msgs/msg/Odometry',
    '/damper/commands': 'std_msgs/msg/Float64MultiArray',
}


def make_messages(n):
    """Known messages per topic, every field of interest set (JointState effort left empty)."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    rng = random.Random(1234)
    out = {topic: [] for topic in TOPICS}
    for i in range(n):
        imu = Imu()
        imu.header.stamp.sec, imu.header.stamp.nanosec = 1000 + i, 1000 * i + 1
        imu.header.frame_id = 'imu_link'
        imu.orientation.x, imu.orientation.w = 0.01 * i, 1.0
        imu.angular_velocity.y = rng.uniform(-1, 1)
        imu.linear_acceleration.x = rng.uniform(-1, 1)
        imu.linear_acceleration.z = 9.81 + rng.uniform(-0.1, 0.1)
        imu.orientation_covariance[0] = -1.0
        imu.angular_velocity_covariance = [float(k + i) for k in range(9)]
        out['/imu/data'].append(imu)
        joints = JointState()
        joints.header.stamp.sec, joints.header.stamp.nanosec = 1000 + i, 7
        joints.name = ['front', 'rear_left', 'rear_right']
        joints.position = [rng.uniform(-0.2, 0.2) for _ in range(3)]
        joints.velocity = [rng.uniform(-1, 1) for _ in range(3)]
        joints.effort = []  # an empty float64[]: the padding trap
        out['/plant/joints'].append(joints)
        odom = Odometry()
        odom.header.stamp.sec = 1000 + i
        odom.header.frame_id, odom.child_frame_id = 'map', 'base_link'
        odom.pose.pose.position.z = rng.uniform(-1, 1)
        odom.pose.pose.orientation.w = 1.0
        odom.pose.covariance[35] = 0.5 + i
        odom.twist.twist.linear.x = 12.0 + 0.1 * i
        out['/plant/odom'].append(odom)
        command = Float64MultiArray()
        command.layout.dim = [MultiArrayDimension(label='dampers', size=2, stride=2)]
        command.data = [rng.uniform(0, 1), rng.uniform(0, 1)]
        out['/damper/commands'].append(command)
    return out


def make_publishers(node, topics=TOPICS):
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    publishers = {}
    for topic, msgtype in topics.items():
        qos = qos_profile_sensor_data if topic.startswith('/imu') else QoSProfile(depth=100)
        publishers[topic] = node.create_publisher(msgdefs.message_class(msgtype), topic, qos)
    return publishers


def publish_all(publishers, messages, period=0.002):
    n = len(next(iter(messages.values())))
    for i in range(n):
        for topic, publisher in publishers.items():
            publisher.publish(messages[topic][i])
        time.sleep(period)


# -- recording over DDS ------------------------------------------------------------------------

@pytest.mark.slow
def test_sigterm_records_every_message_readable_by_rosbags_and_mcap_ros2(
        tmp_path, rclpy_context, recorders):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    domain = next_domain_id()
    context = rclpy_context(domain)
    output = tmp_path / 'run.mcap'
    recorders.append(Recorder(tmp_path, domain, output, topics=list(TOPICS),
                              flush_period=0.2, seed=42, scenario="'head seas, Hs 0.5 m'"))
    node = make_node(context, 'test_publisher')
    publishers = make_publishers(node)
    wait_matched(publishers.values())
    n = 40
    messages = make_messages(n)
    publish_all(publishers, messages)
    expected_counts = {topic: n for topic in TOPICS}
    wait_for(lambda: recorded_counts(output) == expected_counts, what='all messages on disk')
    assert recorders[0].signal(signal.SIGTERM) == 0, recorders[0].text()
    node.destroy_node()

    # rosbags, reading the bare .mcap file
    got = {topic: [] for topic in TOPICS}
    with AnyReader([output]) as reader:
        for connection, _, raw in reader.messages():
            got[connection.topic].append(reader.deserialize(raw, connection.msgtype))
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
    for topic in TOPICS:
        assert len(got[topic]) == n, topic
        for sent, read in zip(messages[topic], got[topic]):
            assert_same(sent, read, topic)

    # mcap_ros2
    got = {topic: [] for topic in TOPICS}
    # (make_reader with the ROS 2 decoder: mcap_ros2.reader is deprecated.)
    with open(output, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            got[channel.topic].append(decoded)
    for topic in TOPICS:
        assert len(got[topic]) == n, topic
        for sent, read in zip(messages[topic], got[topic]):
            assert_same(sent, read, topic)

    # bag metadata, channels and run information
    bag = open_bag(output)
    assert bag.complete and bag.header.profile == 'ros2'
    meta = bag.rosbag2_metadata()
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == 4 * n
    topics_meta = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert {name: t['message_count'] for name, t in topics_meta.items()} == expected_counts
    for name, msgtype in TOPICS.items():
        info = bag.topics[name]
        assert info.msgtype == msgtype and info.count == n
        assert info.type_hash == msgdefs.type_hash(msgtype)
        assert info.type_hash.startswith('RIHS01_')
        offered = yaml.safe_load(info.offered_qos_profiles)
        want = 'best_effort' if name.startswith('/imu') else 'reliable'
        assert [q['reliability'] for q in offered] == [want]
        assert topics_meta[name]['topic_metadata']['offered_qos_profiles'] == offered
        assert topics_meta[name]['topic_metadata']['type_description_hash'] == info.type_hash
    assert bag.run_info['seed'] == '42'
    assert bag.run_info['scenario'] == 'head seas, Hs 0.5 m'
    assert 'bag_recorder' in yaml.safe_load(bag.run_info['recorder_parameters'])

    # numpy columns; publish_time is the header stamp
    imu = bag.columns('/imu/data')
    stamps_ns = [(1000 + i) * 10**9 + 1000 * i + 1 for i in range(n)]
    assert imu['publish_time'].tolist() == stamps_ns
    assert np.allclose(imu['stamp'], np.asarray(stamps_ns) * 1e-9)
    assert np.array_equal(imu['linear_acceleration.z'],
                          [m.linear_acceleration.z for m in messages['/imu/data']])
    assert imu['angular_velocity_covariance'].shape == (n, 9)
    joints = bag.columns('/plant/joints')
    assert joints['position'].shape == (n, 3) and joints['effort'].shape == (n, 0)
    assert np.all(np.diff(imu['log_time']) >= 0)
    log = recorders[0].text()
    assert 'SIGTERM' in log and f'/plant/odom: {n} messages' in log


@pytest.mark.slow
def test_the_bag_holds_every_reliable_sample_when_the_recorders_receive_buffer_overflows(
        tmp_path, rclpy_context, recorders):
    """Datagrams lost at the recorder (its UDP buffer overflowing under a best-effort flood of
    20 kB samples) are resent on reliable topics: every sample, in order. The recorder's
    history (queue_depth) holds what arrives while a repair is due. The reliable samples are
    20 kB too: a small datagram still fits where a large one does not, and is never lost."""
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import String
    from sealab_ros.nodes.common import RELIABLE_QOS
    domain = next_domain_id()
    context = rclpy_context(domain)
    output = tmp_path / 'lossy.mcap'
    node = make_node(context, 'test_publisher')
    counted = node.create_publisher(String, '/counted', RELIABLE_QOS)
    flood = node.create_publisher(String, '/flood', qos_profile_sensor_data)
    recorders.append(Recorder(tmp_path, domain, output, flush_period=0.2,
                              profile=small_receive_buffer_profile(tmp_path / 'small.xml')))
    wait_matched([counted, flood])
    n, burst, max_rounds = 200, 16, 3
    big = String(data='x' * 20000)
    sent_ns = []

    def lateness():
        """Each /counted sample's log time (the recorder's wall clock, as the test's) less its
        send time: one whose datagram was lost comes after the next heartbeat (100 ms)."""
        got = [(int(msg.data.split(':', 1)[0]), log_ns) for _, log_ns, _, msg in
               open_bag(output, allow_truncated=True).messages(['/counted'])]
        assert [i for i, _ in got] == list(range(len(sent_ns))), 'lost or out of order'
        return (np.array([log_ns for _, log_ns in got]) - np.asarray(sent_ns)) * 1e-9

    # Rounds until a reliable sample has been resent (nearly always the first): a slower
    # machine sends the bursts less densely, and loses less.
    for _ in range(max_rounds):
        for i in range(len(sent_ns), len(sent_ns) + n):
            for j in range(burst):
                flood.publish(big)
                if j == burst // 2:
                    sent_ns.append(time.time_ns())
                    counted.publish(String(data=f'{i}:' + 'y' * 20000))
            time.sleep(0.005)
        wait_for(lambda: recorded_counts(output).get('/counted') == len(sent_ns),
                 what=f'{len(sent_ns)} samples of /counted on disk')
        if lateness().max() > 0.05:
            break
    assert recorders[0].signal(signal.SIGINT) == 0, recorders[0].text()
    node.destroy_node()
    late = lateness()        # the closed bag: every sample, in order
    flooded = open_bag(output).topics['/flood'].count
    sent = len(sent_ns)
    print(f'\n/flood: {flooded} of {sent * burst} recorded; /counted: all {sent}, '
          f'{int(np.sum(late > 0.05))} of them over 50 ms late, at most {1e3 * late.max():.0f} ms')
    assert flooded < sent * burst, 'the recorder lost no datagram: no test'
    assert late.max() > 0.05, 'no reliable sample was lost and resent: no test'


@pytest.mark.slow
def test_sigint_closes_the_bag_recording_all_topics(tmp_path, rclpy_context, recorders):
    domain = next_domain_id()
    context = rclpy_context(domain)
    output = tmp_path / 'sigint.mcap'
    topics = {'/plant/joints': TOPICS['/plant/joints']}
    node = make_node(context, 'test_publisher')
    publishers = make_publishers(node, topics)
    # no topics parameter: every topic discovered is recorded
    recorders.append(Recorder(tmp_path, domain, output, flush_period=0.2))
    wait_matched(publishers.values())
    messages = {t: make_messages(25)[t] for t in topics}
    publish_all(publishers, messages)
    wait_for(lambda: recorded_counts(output).get('/plant/joints') == 25, what='messages on disk')
    assert recorders[0].signal(signal.SIGINT) == 0, recorders[0].text()
    node.destroy_node()
    bag = open_bag(output)            # complete: no allow_truncated needed
    assert bag.complete and bag.topics['/plant/joints'].count == 25
    assert '/rosout' in bag.topics    # found without being named
    assert bag.rosbag2_metadata()['message_count'] == bag.message_count
    assert 'SIGINT' in recorders[0].text()


def test_a_run_keeps_its_t0_stamps_and_an_unset_header_falls_back(
        tmp_path, rclpy_context, recorders):
    """Audit finding 9: a header stamp of exactly 0 was stored as the publisher's wall-clock
    source timestamp, so the t = 0 message of each topic of a lockstep bag had a publish time of
    ~1.7e9 s before 0.005, 0.01 ... s. Recording a run (here as sealab run records one: the
    scenario file, a lockstep scenario, on the wall clock) keeps it at 0; a recording of other
    publishers still takes a zero stamp as unset (the source timestamp)."""
    import os
    from sensor_msgs.msg import Imu, JointState
    domain = next_domain_id()
    context = rclpy_context(domain)
    scenario = os.path.join(os.path.dirname(__file__), '..', 'config', 'scenarios',
                            'default.yaml')
    topics = {'/imu/data': TOPICS['/imu/data'], '/plant/joints': TOPICS['/plant/joints']}
    node = make_node(context, 'test_publisher')
    publishers = make_publishers(node, topics)
    run = tmp_path / 'run.mcap'
    other = tmp_path / 'other.mcap'
    recorders.append(Recorder(tmp_path, domain, run, topics=list(topics), flush_period=0.2,
                              scenario_file=os.path.abspath(scenario), publish_time='header'))
    recorders.append(Recorder(tmp_path, domain, other, topics=list(topics), flush_period=0.2))
    wait_for(lambda: all(p.get_subscription_count() >= 2 for p in publishers.values()),
             what='both recorders to subscribe')
    n, period = 20, 5_000_000
    for i in range(n):
        imu = Imu()   # stamped as the graph stamps: simulated time from t = 0
        imu.header.stamp.sec, imu.header.stamp.nanosec = divmod(i * period, 10**9)
        publishers['/imu/data'].publish(imu)
        publishers['/plant/joints'].publish(JointState(name=['a']))   # header left unset
        time.sleep(0.002)
    want = {topic: n for topic in topics}
    wait_for(lambda: recorded_counts(run) == want and recorded_counts(other) == want,
             what='all messages on disk')
    for recorder in recorders:
        assert recorder.signal(signal.SIGINT) == 0, recorder.text()
    node.destroy_node()

    stamps = [i * period for i in range(n)]
    bag = open_bag(run)
    imu = bag.columns('/imu/data')
    assert imu['publish_time'].tolist() == stamps        # 0, 0.005 ... s: rising from 0
    assert np.all(np.diff(imu['publish_time']) > 0)
    assert bag.columns('/plant/joints')['publish_time'].tolist() == [0] * n  # the stamps
    assert bag.run_info['use_sim_time'] == 'false' and 'time_mode' not in bag.run_info

    bag = open_bag(other)
    imu = bag.columns('/imu/data')
    assert imu['publish_time'].tolist()[1:] == stamps[1:]
    for times in (imu['publish_time'][:1], bag.columns('/plant/joints')['publish_time']):
        assert np.all(times > 10**18)                    # unset: the source timestamp
    joints = bag.columns('/plant/joints')
    assert np.all(np.abs(joints['log_time'] - joints['publish_time']) < 10**9)


def test_recorder_time_mode_parameter(tmp_path):
    """time_mode is stored in the run record; one that is not a mode is refused."""
    from sealab_ros.nodes.bag_recorder import scenario_time_mode
    assert scenario_time_mode('name: x\ntime_mode: sim\n') == 'sim'
    assert scenario_time_mode('name: x\n') == 'lockstep'        # as core.scenario reads it
    assert scenario_time_mode('head seas, Hs 0.5 m') is None
    assert scenario_time_mode('') is None and scenario_time_mode('a: [') is None
    result = subprocess.run(
        [sys.executable, '-m', 'sealab_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output:={tmp_path / "x.mcap"}', '-p', 'time_mode:=fast'],
        env=ros_env(next_domain_id()), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "time_mode = 'fast': must be one of lockstep, sim, real" in result.stderr
    assert not (tmp_path / 'x.mcap').exists()


def _prefix_messages_via_mcap(path):
    """Messages of a file without footer, read with mcap's summary-less stream reader."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    out = []
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Message):
                    out.append(bytes(record.data))
        except EndOfFile:
            pass
    return out


@pytest.mark.slow
def test_sigkill_leaves_complete_chunks_readable(tmp_path, rclpy_context, recorders):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    domain = next_domain_id()
    context = rclpy_context(domain)
    topics = {'/plant/joints': TOPICS['/plant/joints']}
    node = make_node(context, 'test_publisher')
    publishers = make_publishers(node, topics)
    n = 400
    messages = {t: make_messages(n)[t] for t in topics}
    sent = messages['/plant/joints']

    # 1. chunks written only when full (4 KiB): the chunk being built is lost, no more
    output = tmp_path / 'killed.mcap'
    recorders.append(Recorder(tmp_path, domain, output, topics=list(topics),
                              chunk_size=4096, flush_period=0.0))
    wait_matched(publishers.values())
    publish_all(publishers, messages, period=0.0005)
    sizes = []

    def settled():
        sizes.append(output.stat().st_size if output.exists() else 0)
        return len(sizes) > 20 and sizes[-1] == sizes[-21] and sizes[-1] > 0
    wait_for(settled, what='the bag to stop growing')
    assert recorders[0].signal(signal.SIGKILL) == -signal.SIGKILL
    with pytest.raises(InputError, match='truncated'):
        open_bag(output)
    raw = _prefix_messages_via_mcap(output)
    per_chunk = 4096 // len(raw[0]) + 1
    assert n - per_chunk <= len(raw) < n
    for i, data in enumerate(raw):   # exactly the first messages, in order, unchanged
        assert_same(sent[i], deserialize_message(data, JointState))
    bag = open_bag(output, allow_truncated=True)
    assert bag.truncated and 'truncated' in bag.recovery
    assert [d for _, _, _, d in bag.raw_messages()] == raw
    assert bag.run_info['package_version']          # written when the file was opened

    # the same file cut inside its last chunk: every chunk before the cut is still read
    cut = tmp_path / 'cut.mcap'
    data = output.read_bytes()
    cut.write_bytes(data[:len(data) - 700])
    recovered = open_bag(cut, allow_truncated=True)
    assert 'ends inside a chunk record' in recovered.recovery or \
        'message_index' in recovered.recovery
    assert recovered.message_count >= len(raw) - 2 * per_chunk
    assert [d for _, _, _, d in recovered.raw_messages()] == raw[:recovered.message_count]

    # 2. with a flush period, everything received before the kill is on disk
    flushed = tmp_path / 'flushed.mcap'
    recorders.append(Recorder(tmp_path, domain, flushed, topics=list(topics),
                              flush_period=0.2, chunk_size=1048576))
    wait_for(lambda: all(p.get_subscription_count() > 1 for p in publishers.values()),
             what='the second recorder to subscribe')
    publish_all(publishers, {t: m[:50] for t, m in messages.items()})
    wait_for(lambda: recorded_counts(flushed) == {'/plant/joints': 50}, what='flushed chunks')
    assert recorders[1].signal(signal.SIGKILL) == -signal.SIGKILL
    bag = open_bag(flushed, allow_truncated=True)
    assert bag.message_count == 50
    node.destroy_node()


# -- refusals ------------------------------------------------------------------------------------

def _valid_bag(path):
    from sensor_msgs.msg import Imu
    with BagWriter(path) as bag:
        for i in range(3):
            bag.write_message('/imu/data', Imu(), log_time=10 + i)
    return path


def test_reader_refusals(tmp_path):
    from mcap.writer import Writer
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(InputError, match=r'empty.mcap: size = 0: file is empty'):
        open_bag(empty)
    noise = tmp_path / 'noise.mcap'
    noise.write_bytes(random.Random(3).randbytes(4096))
    with pytest.raises(InputError, match='noise.mcap: magic .*not an MCAP file'):
        open_bag(noise)
    with pytest.raises(InputError, match='does not exist'):
        open_bag(tmp_path / 'absent.mcap')
    good = _valid_bag(tmp_path / 'good.mcap')
    header_cut = tmp_path / 'header_cut.mcap'
    header_cut.write_bytes(good.read_bytes()[:14])
    with pytest.raises(InputError, match='header_cut.mcap: .*truncated'):
        open_bag(header_cut, allow_truncated=True)
    magic_cut = tmp_path / 'magic_cut.mcap'
    magic_cut.write_bytes(good.read_bytes()[:5])
    with pytest.raises(InputError, match='truncated inside the MCAP magic'):
        open_bag(magic_cut)
    other = tmp_path / 'other_profile.mcap'
    with open(other, 'wb') as f:
        writer = Writer(f)
        writer.start(profile='ros1', library='test')
        schema = writer.register_schema('std_msgs/String', 'ros1msg', b'string data')
        channel = writer.register_channel('/chatter', 'ros1', schema)
        writer.add_message(channel, log_time=1, data=b'\x00\x00\x00\x00', publish_time=1)
        writer.finish()
    with pytest.raises(InputError, match=r"profile = 'ros1': must be 'ros2'"):
        open_bag(other)
    bag = open_bag(good)
    with pytest.raises(InputError, match=r"topic = '/nope': is not in the bag \(topics: /imu"):
        bag.columns('/nope')
    no_footer = tmp_path / 'no_footer.mcap'
    no_footer.write_bytes(good.read_bytes()[:-40])
    with pytest.raises(InputError, match='no_footer.mcap: end of file .*truncated'):
        open_bag(no_footer)


def test_writer_refuses_existing_file(tmp_path):
    existing = _valid_bag(tmp_path / 'exists.mcap')
    before = existing.read_bytes()
    with pytest.raises(InputError, match='file exists; refusing to overwrite'):
        BagWriter(existing)
    assert existing.read_bytes() == before


@pytest.mark.slow
def test_recorder_refuses_existing_output(tmp_path):
    existing = tmp_path / 'taken.mcap'
    existing.write_bytes(b'precious')
    env = ros_env(next_domain_id())
    result = subprocess.run(
        [sys.executable, '-m', 'sealab_ros.nodes.bag_recorder', '--ros-args',
         '-p', f'output:={existing}'], env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'file exists; refusing to overwrite' in result.stderr
    assert existing.read_bytes() == b'precious'


# -- offline: serialization padding and definitions ------------------------------------------

def test_serialize_message_padding_is_trimmed_for_strict_readers(tmp_path):
    from rclpy.serialization import serialize_message
    from rosbags.serde import SerdeError
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState
    typestore = get_typestore(Stores.ROS2_JAZZY)
    msgtype = 'sensor_msgs/msg/JointState'
    msg = JointState(name=['a', 'b'], position=[1.0, 2.0], velocity=[3.0, 4.0], effort=[])
    padded = serialize_message(msg)
    with pytest.raises(SerdeError):          # the trap: rclpy's estimate-sized buffer
        typestore.deserialize_cdr(padded, msgtype)
    trimmed = msgdefs.trim_cdr(padded, msgtype)
    assert trimmed == padded[:len(trimmed)] and len(trimmed) % 4 == 0
    decoded = typestore.deserialize_cdr(trimmed, msgtype)
    assert_same(msg, decoded)
    path = tmp_path / 'trim.mcap'
    with BagWriter(path) as bag:
        bag.write_message('/joints', msg, log_time=5)
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        (connection, _, raw), = list(reader.messages())
        assert_same(msg, reader.deserialize(raw, connection.msgtype))


def test_message_definition_layout():
    text = msgdefs.message_definition('nav_msgs/msg/Odometry')
    sections = text.split('=' * 80 + '\n')
    assert sections[0].startswith('# This represents an estimate')
    names = [s.splitlines()[0] for s in sections[1:]]
    assert names[0] == 'MSG: std_msgs/msg/Header'
    assert 'MSG: geometry_msgs/msg/TwistWithCovariance' in names
    assert len(names) == len(set(names))
    assert msgdefs.type_hash('sensor_msgs/msg/Imu').startswith('RIHS01_')
    with pytest.raises(msgdefs.DefinitionNotFoundError, match='no .msg file for nosuch_msgs'):
        msgdefs.message_definition('nosuch_msgs/msg/Thing')
