"""Where the graph's DDS traffic goes: on the tests' set-up (ros_env) and on a LOCALHOST request
(graph_env), UDP on 127.0.0.1 only, with no shared-memory transport (see
sealab_ros.graph.localhost_only_env for why), and the nodes still talk."""
import json
import os
import re
import sys
import xml.etree.ElementTree as ET

import pytest

from ros_test_utils import (DDS_ENV_NAMES, FASTDDS_XML_NS, InProcessNode, REPO_ROOT,
                            RunningProcess, fixture, ros_env, small_receive_buffer_profile,
                            wait_for)
from sealab_ros.graph import (LOCALHOST_UDP_PROFILE, WRITER_TIMES_PROFILE, graph_env,
                              localhost_only_env)

LOOPBACK_HEX = '0100007F'  # 127.0.0.1 as /proc/net/udp writes it (little-endian)


def udp_sockets(pid):
    """[(address hex, port)] of the UDP sockets process ``pid`` holds, IPv4 and IPv6."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            found = re.fullmatch(r'socket:\[(\d+)\]', os.readlink(f'/proc/{pid}/fd/{fd}'))
        except OSError:   # closed meanwhile
            continue
        if found:
            inodes.add(found.group(1))
    sockets = []
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        with open(table) as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                if fields[9] in inodes:
                    address, port = fields[1].split(':')
                    sockets.append((address, int(port, 16)))
    return sockets


def shared_memory_use(pid):
    """Fast DDS shared-memory segments mapped and shared-memory threads running in ``pid``."""
    with open(f'/proc/{pid}/maps') as maps:
        segments = sorted({m for m in re.findall(r'/dev/shm/(fastrtps_\S+)', maps.read())})
    threads = []
    for task in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{task}/comm') as comm:
                name = comm.read().strip()
        except OSError:
            continue
        if name.startswith('dds.shm'):
            threads.append(name)
    return segments, threads


@pytest.mark.ros
def test_a_node_on_ros_env_talks_over_udp_on_loopback_without_shared_memory(
        tmp_path, monkeypatch):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    env = ros_env(log_dir=tmp_path)
    peer = InProcessNode(int(env['ROS_DOMAIN_ID']), monkeypatch, tmp_path, 'transport_peer')
    talker = RunningProcess([sys.executable, fixture('talker.py'), '--ros-args',
                             '-p', 'rate_hz:=100.0'], env)
    try:
        peer.listen(Float64, 'chatter',
                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        assert wait_for(lambda: peer.count('chatter') >= 20, 30.0), talker.text()[-3000:]
        sockets = udp_sockets(talker.pid)
        segments, threads = shared_memory_use(talker.pid)
    finally:
        talker.cleanup()
        peer.close()
    assert sockets, 'the talker holds no UDP socket'
    assert all(address == LOOPBACK_HEX for address, _ in sockets), sockets
    assert segments == [] and threads == [], (segments, threads)


@pytest.mark.ros
def test_participants_past_the_default_initial_peer_range_find_each_other(tmp_path, monkeypatch):
    """Loopback has no multicast: participants meet through announcements to the initial
    peers' ports, participant ids 0..maxInitialPeersRange-1. Fast DDS's default range is 4; the
    peer here is the seventh participant and hears talkers of ids 4 and 5 as well."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    env = ros_env(log_dir=tmp_path)
    talkers = []
    peer = None
    try:
        for index in range(6):
            talkers.append(RunningProcess(
                [sys.executable, fixture('talker.py'), '--ros-args', '-p', 'rate_hz:=20.0',
                 '-r', f'chatter:=chatter_{index}'], env))
        # All six have their participant (and its ports) before the peer takes the next id.
        assert wait_for(lambda: all(len(udp_sockets(t.pid)) >= 3 for t in talkers), 30.0)
        peer = InProcessNode(int(env['ROS_DOMAIN_ID']), monkeypatch, tmp_path, 'range_peer')
        for index in range(6):
            peer.listen(Float64, f'chatter_{index}',
                        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        heard = wait_for(lambda: all(peer.count(f'chatter_{i}') > 0 for i in range(6)), 30.0)
        counts = {i: peer.count(f'chatter_{i}') for i in range(6)}
    finally:
        for talker in talkers:
            talker.cleanup()
        if peer is not None:
            peer.close()
    assert heard, f'messages per talker: {counts}'


def test_graph_env_gives_a_localhost_request_the_loopback_profile():
    asked = graph_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '7'})
    assert asked['FASTRTPS_DEFAULT_PROFILES_FILE'] == LOCALHOST_UDP_PROFILE
    assert asked['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert asked['ROS_DOMAIN_ID'] == '7'
    assert 'FASTDDS_BUILTIN_TRANSPORTS' not in asked   # the profile names the transport
    assert os.path.isfile(LOCALHOST_UDP_PROFILE)
    # Static peers need the LOCALHOST range itself; a caller's own profile is theirs.
    peers = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'}
    assert graph_env(peers)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    own = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTRTPS_DEFAULT_PROFILES_FILE': 'x.xml'}
    assert graph_env(own)['FASTRTPS_DEFAULT_PROFILES_FILE'] == 'x.xml'
    # The default range keeps UDP by the builtin-transports switch, on every interface, with
    # the reliable writers' heartbeat of the profile that names no transport.
    default = graph_env({})
    assert default['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert default['FASTRTPS_DEFAULT_PROFILES_FILE'] == WRITER_TIMES_PROFILE
    assert graph_env({'FASTDDS_DEFAULT_PROFILES_FILE': 'y.xml'}).get(
        'FASTRTPS_DEFAULT_PROFILES_FILE') is None


def test_localhost_only_env_drops_what_would_fight_the_profile():
    env = localhost_only_env({'ROS_LOCALHOST_ONLY': '1', 'ROS_STATIC_PEERS': 'a',
                              'FASTDDS_BUILTIN_TRANSPORTS': 'SHM', 'PATH': '/bin'})
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'PATH': '/bin',
                   'FASTRTPS_DEFAULT_PROFILES_FILE': LOCALHOST_UDP_PROFILE,
                   'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}


NS = FASTDDS_XML_NS
HEARTBEAT_PERIOD = 0.1   # s, the profiles' (Fast DDS's default: 3 s)


def writer_profiles(path):
    return ET.parse(path).getroot().findall('dds:profiles/dds:data_writer', NS)


def test_both_profiles_give_every_reliable_writer_a_100_ms_heartbeat():
    """The graph's two profiles carry one default data_writer profile, the same, and only
    its times: rmw_fastrtps puts the ROS QoS over it."""
    loopback, times = writer_profiles(LOCALHOST_UDP_PROFILE), writer_profiles(WRITER_TIMES_PROFILE)
    assert len(loopback) == len(times) == 1
    assert ET.tostring(loopback[0]) == ET.tostring(times[0])
    writer = times[0]
    assert writer.get('is_default_profile') == 'true'
    assert [child.tag.split('}')[1] for child in writer] == ['times']
    period = writer.find('dds:times/dds:heartbeatPeriod', NS)
    assert (float(period.find('dds:sec', NS).text) + 1e-9 * float(
        period.find('dds:nanosec', NS).text)) == pytest.approx(HEARTBEAT_PERIOD)
    # The profile that names no transport names nothing else either.
    assert [child.tag.split('}')[1] for child in ET.parse(WRITER_TIMES_PROFILE).getroot().find(
        'dds:profiles', NS)] == ['data_writer']


@pytest.mark.ros
def test_a_reliable_sample_lost_at_the_end_of_its_writers_traffic_comes_within_a_heartbeat(
        tmp_path):
    """A lockstep loop waits for each sample it sends, so a lost datagram is not followed by
    another that would tell the reader of the gap: only the writer's periodic heartbeat does.
    Here the reader's receive buffer overflows under a best-effort flood with a reliable probe
    in its middle. Measured with Fast DDS's 3 s default: probe latencies 2.9 s median, 7.0 s
    at most (head of line: a lost probe holds back the next ones); with the profile's
    100 ms: 113 ms, every probe lost once and resent after the next heartbeat."""
    cycles, flood, period = 10, 50, 0.5
    env = ros_env(log_dir=tmp_path)
    reader_env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=small_receive_buffer_profile(
        tmp_path / 'small_buffer.xml'))
    args = [str(cycles), str(flood), str(period)]
    reader = RunningProcess([sys.executable, fixture('lossy_probe.py'), 'reader', *args],
                            reader_env)
    writer = RunningProcess([sys.executable, fixture('lossy_probe.py'), 'writer', *args], env)
    try:
        line = reader.wait_for_output('"latencies"', 60.0 + cycles * period)
    finally:
        reader.cleanup()
        writer.cleanup()
    assert line, reader.text()[-3000:] + writer.text()[-3000:]
    result = json.loads(line)
    latencies = result['latencies']
    print(f"\nprobes {len(latencies)} of {cycles}, latency (ms) "
          f"{[round(1e3 * t, 1) for t in latencies]}; floods {result['floods']} of "
          f"{result['sent']}")
    assert result['floods'] < 0.9 * result['sent'], 'the reader lost no datagram: no test'
    assert len(latencies) == cycles, result
    assert max(latencies) > 0.5 * HEARTBEAT_PERIOD, 'no probe was lost and resent: no test'
    assert max(latencies) < 10 * HEARTBEAT_PERIOD, result   # the 3 s default: >= 2.9 s


def test_sealab_dds_env_prints_what_sealab_run_gives_its_nodes():
    """`eval "$(sealab dds-env)"` in a shell gives ros2 run / ros2 launch nodes graph_env's
    DDS settings: the profile with the writers' heartbeat, UDP; and drops what it drops."""
    import subprocess
    base = {k: v for k, v in os.environ.items() if k not in DDS_ENV_NAMES}
    script = ('eval "$("$PYTHON" -m sealab_ros.cli dds-env)" && '
              'echo "$FASTRTPS_DEFAULT_PROFILES_FILE|$FASTDDS_BUILTIN_TRANSPORTS|'
              '${ROS_LOCALHOST_ONLY-unset}|$ROS_AUTOMATIC_DISCOVERY_RANGE"')
    cases = [({}, f'{WRITER_TIMES_PROFILE}|UDPv4|unset|'),
             ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_LOCALHOST_ONLY': '1'},
              f'{LOCALHOST_UDP_PROFILE}||unset|SUBNET'),
             ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/own profile.xml'},
              '/etc/own profile.xml||unset|')]   # a profile of one's own names its transports
    for extra, expected in cases:
        env = dict(base, PYTHON=sys.executable, PYTHONPATH=str(REPO_ROOT), **extra)
        out = subprocess.run(['bash', '-c', script], env=env, capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == expected, (extra, out.stdout, out.stderr)
