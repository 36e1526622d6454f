"""The plant and its controller on two hosts: two network namespaces joined by a veth pair.

Namespace A (10.213.7.1/24) runs the sea and the plant, namespace B (10.213.7.2/24) the
controller; each has ``lo`` up and no other interface, so the loop can only close over DDS
across the veth. The namespaces and the veth are made per test (named after this pid) and always
deleted by the fixture, even when a test fails. The tests are skipped, with the reason, only where
the machine cannot create or enter a network namespace (not root, no CAP_NET_ADMIN or
CAP_SYS_ADMIN, no ``ip``).

Discovery across the namespaces, as measured here with Fast DDS (Jazzy wheels):

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (the Jazzy default) with
  ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` and the same ``ROS_DOMAIN_ID`` on both sides works
  as it is: SPDP multicast crosses the veth without a multicast route (there is no
  ``224.0.0.0/4`` route and no default route in either namespace; Fast DDS picks the outgoing
  interface of every locator itself).
- ``LOCALHOST`` on both sides with ``ROS_STATIC_PEERS`` = the other side's address works too
  (static peers are contacted whatever the range, as the Jazzy discovery table says for
  different hosts).
- ``LOCALHOST`` without static peers (what the other tests used before ``ros_env`` took its
  loopback profile) carries nothing across: the namespaces really are two hosts to DDS.
  ``OFF`` ignores static peers.
- With the veth down, the nodes inside A still find each other, but only after ~3 s (no
  multicast carrier: they meet at the next unicast announcement).
- Matching across the veth is not always quick: a node started after its peer was heard
  either within ~0.1 s or only after 1.3-2.3 s (measured from the talker's start with the
  listener up for 1-3 s), in both discovery modes, and so was a pair in one namespace on
  localhost-only discovery. The slow case waits for the peer's next participant announcement
  (Fast DDS sends one every 3 s): with a 0.25 s ``leaseAnnouncement`` in an XML profile every
  first message came within 0.3 s. So the plant here waits START_DELAY (> 3 s) before t = 0,
  or its first truth would go out before the controller in B has matched and that period
  would time out (seen once in ~20 runs with a 2 s delay).
"""
import ast
import itertools
import os
import re
import shutil
import subprocess

import pytest
import yaml

from ros_test_utils import PYTHON, REPO_ROOT, RunningProcess, fixture, next_domain_id, ros_env
from sealab_ros.graph import WRITER_TIMES_PROFILE
from sealab_ros.core.scenario import load_scenario, scenario_path

pytestmark = pytest.mark.ros

ADDRESS_A = '10.213.7.1'
ADDRESS_B = '10.213.7.2'
PREFIX_LENGTH = 24
IP_TIMEOUT = 10.0           # s for one `ip` command
START_DELAY = 4.0           # s the plant waits before t = 0: > one 3 s announcement period
LISTEN_TIMEOUT = 20.0       # s for the listener to hear its messages
SILENCE = 4.0               # s of no data that count as "nothing crosses" (> 3 s, as above)
WAVE_TIMEOUT = 15.0         # s for the first wave block (local discovery in A, see above)
RUN_TIMEOUT = 40.0          # s for a plant run to end by itself
#: The plant's bound on its wait for the loop before t = 0. This graph has no IMU nodes
#: (loop_imus ['']), so the wait ends when the controller across the namespaces matches,
#: within one 3 s announcement period.
LOOP_SUBSCRIBER_TIMEOUT = 10.0
LOOP_COMMAND_TIMEOUT = 5.0  # s lockstep wait per period when the loop is closed
CUT_COMMAND_TIMEOUT = 0.02  # s per period when the link is cut: every period times out
CONTROLLER_STALE_TIMEOUT = 2 * RUN_TIMEOUT  # s: no fallback commands during a run
WANTED_MESSAGES = 20
_RUN_FINISHED = re.compile(r'run finished: (\{.*\})')
_pairs = itertools.count()

# Discovery settings per side: {'ROS_AUTOMATIC_DISCOVERY_RANGE': ..., 'ROS_STATIC_PEERS': ...}.
SUBNET = ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
          {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
STATIC_PEERS = ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': ADDRESS_B},
                {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': ADDRESS_A})
LOCALHOST_ONLY = ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
                  {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
DISCOVERY = {'subnet-multicast': SUBNET, 'localhost-static-peers': STATIC_PEERS}

CONTROLLER_MODULE = 'sealab_ros.nodes.damper_controller'


def controller_args(scenario):
    """The controller in B: answers every truth stamp with a damper command stamped the same.

    Its stale fallback is put beyond the test: otherwise, idle during the plant's start delay,
    it would answer stamp 0 itself (the sim clock stands at 0) and the loop would not be
    closed by a truth answer in every period.
    """
    return ['-m', CONTROLLER_MODULE, '--ros-args', '-p', f'scenario:={scenario}',
            '-p', 'source:=truth', '-p', 'use_sim_time:=true',
            '-p', f'stale_timeout:={CONTROLLER_STALE_TIMEOUT}']


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, timeout=IP_TIMEOUT, check=check)


class NetnsPair:
    """Two namespaces joined by a veth pair: A at ADDRESS_A, B at ADDRESS_B."""

    def __init__(self, tag):
        self.ns = {'a': f'sltest{tag}a', 'b': f'sltest{tag}b'}
        self.veth = {'a': f'slv{tag}a', 'b': f'slv{tag}b'}  # interface names <= 15 chars
        self.address = {'a': ADDRESS_A, 'b': ADDRESS_B}
        self.created = []

    def create_first(self):
        """Make namespace A; the caller skips the test if this fails."""
        _ip('netns', 'add', self.ns['a'])
        self.created.append(self.ns['a'])
        _ip('netns', 'exec', self.ns['a'], 'true')  # entering needs mounts (CAP_SYS_ADMIN)

    def create_rest(self):
        _ip('netns', 'add', self.ns['b'])
        self.created.append(self.ns['b'])
        _ip('link', 'add', self.veth['a'], 'type', 'veth', 'peer', 'name', self.veth['b'])
        for side in 'ab':
            _ip('link', 'set', self.veth[side], 'netns', self.ns[side])
            _ip('-n', self.ns[side], 'addr', 'add',
                f'{self.address[side]}/{PREFIX_LENGTH}', 'dev', self.veth[side])
            _ip('-n', self.ns[side], 'link', 'set', 'lo', 'up')
            _ip('-n', self.ns[side], 'link', 'set', self.veth[side], 'up')

    def set_link(self, side, state):
        _ip('-n', self.ns[side], 'link', 'set', self.veth[side], state)

    def delete(self):
        """Delete what was made; deleting a namespace destroys the veth end inside it."""
        for name in reversed(self.created):
            _ip('netns', 'del', name, check=False)
        # A veth left in the root namespace (setup failed before moving it) goes too.
        for side in 'ab':
            if _ip('link', 'show', self.veth[side], check=False).returncode == 0:
                _ip('link', 'del', self.veth[side], check=False)

    def command(self, side, args):
        """``args`` run inside the namespace of ``side``."""
        return ['ip', 'netns', 'exec', self.ns[side], *[str(a) for a in args]]


@pytest.fixture
def netns():
    if shutil.which('ip') is None:
        pytest.skip('needs the `ip` command (iproute2) to create network namespaces')
    pair = NetnsPair(f'{os.getpid()}{next(_pairs)}')
    try:
        try:
            pair.create_first()
        except subprocess.CalledProcessError as error:
            reason = (error.stderr or '').strip()
            if 'File exists' in reason:  # a name clash, not a machine that cannot do it
                pytest.fail(f'network namespace {pair.ns["a"]} exists already: {reason}')
            pytest.skip(f'this machine cannot create or enter a network namespace '
                        f'(needs root or CAP_NET_ADMIN and CAP_SYS_ADMIN): '
                        f'`ip {" ".join(error.cmd[1:])}` said: {reason}')
        pair.create_rest()
        yield pair
    finally:
        pair.delete()


def child_env(tmp_path, domain_id, discovery):
    env = ros_env(domain_id, log_dir=tmp_path / 'ros_log')
    # The discovery modes under test, not ros_env's loopback profile (it would keep each side
    # on its own 127.0.0.1): UDP and the writers' times, as the graph's default.
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = WRITER_TIMES_PROFILE
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env.update(discovery)
    return env


def start(pair, side, env, args):
    return RunningProcess(pair.command(side, [PYTHON, *args]), env, cwd=REPO_ROOT)


def cleanup(*processes):
    for process in processes:
        if process is not None:
            process.cleanup()


def run_counts(plant):
    """The counters of the plant's `run finished: {...}` log line."""
    line = plant.wait_for_output(_RUN_FINISHED, 0.0)
    assert line, f'the plant did not report its run:\n{plant.text()}'
    return ast.literal_eval(_RUN_FINISHED.search(line).group(1))


# ---------------------------------------------------------------------------- data flows


@pytest.mark.parametrize('discovery', DISCOVERY.values(), ids=DISCOVERY.keys())
def test_talker_in_a_reaches_listener_in_b(netns, tmp_path, discovery):
    domain_id = next_domain_id()
    listener = talker = None
    try:
        listener = start(netns, 'b', child_env(tmp_path, domain_id, discovery[1]), [
            fixture('listener.py'), '--ros-args',
            '-p', f'finish_after_messages:={WANTED_MESSAGES}'])
        talker = start(netns, 'a', child_env(tmp_path, domain_id, discovery[0]), [
            fixture('talker.py')])
        code = listener.wait(timeout=LISTEN_TIMEOUT)
        assert code == 0, f'listener:\n{listener.text()}\ntalker:\n{talker.text()}'
        assert f'heard {WANTED_MESSAGES} messages' in listener.text()
    finally:
        cleanup(talker, listener)


def test_localhost_only_discovery_does_not_cross(netns, tmp_path):
    """The namespaces are two hosts to DDS: localhost-only nodes in A and B never meet."""
    domain_id = next_domain_id()
    listener = talker = None
    try:
        listener = start(netns, 'b', child_env(tmp_path, domain_id, LOCALHOST_ONLY[1]), [
            fixture('listener.py')])
        talker = start(netns, 'a', child_env(tmp_path, domain_id, LOCALHOST_ONLY[0]), [
            fixture('talker.py')])
        assert talker.wait_for_output('talker ready', LISTEN_TIMEOUT), talker.text()
        assert listener.wait_for_output('listener ready', LISTEN_TIMEOUT), listener.text()
        assert not listener.wait_for_output('heard first message', SILENCE), listener.text()
    finally:
        cleanup(talker, listener)


# ---------------------------------------------------------------------------- the loop


def loop_scenario(tmp_path):
    """The default scenario, 1 s long, with the truth published every control period."""
    with open(scenario_path('default'), encoding='utf-8') as handle:
        raw = yaml.safe_load(handle)
    raw.update(duration=1.0, ramp_time=0.3, output_rate=200.0, control={'law': 'passive'})
    path = tmp_path / 'netns_loop.yaml'
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding='utf-8')
    return str(path)


def run_loop(pair, tmp_path, discovery, *, command_timeout, cut_link=False):
    """Sea and plant in A, controller in B; the plant must end by itself with exit 0.

    Returns (the plant's run counters, the three logs for assertion messages, the periods).
    """
    path = loop_scenario(tmp_path)
    domain_id = next_domain_id()
    env_a = child_env(tmp_path, domain_id, discovery[0])
    env_b = child_env(tmp_path, domain_id, discovery[1])
    if cut_link:
        pair.set_link('b', 'down')
    controller = sea = plant = None
    try:
        controller = start(pair, 'b', env_b, controller_args(path))
        sea = start(pair, 'a', env_a, [
            '-m', 'sealab_ros.nodes.wave_generator', '--ros-args', '-p', f'scenario:={path}',
            '-p', 'time_mode:=lockstep', '-p', 'use_sim_time:=true'])
        plant = start(pair, 'a', env_a, [
            '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '-p', f'scenario:={path}',
            '-p', 'time_mode:=lockstep', '-p', f'command_timeout:={command_timeout}',
            '-p', f'start_delay:={START_DELAY}', '-p', f'wave_timeout:={WAVE_TIMEOUT}',
            # With the link cut no controller ever matches: do not wait for one before t = 0.
            '-p', f'subscriber_timeout:={2.0 if cut_link else LOOP_SUBSCRIBER_TIMEOUT}',
            '-p', "loop_imus:=['']",  # no IMU nodes here: the controller reads the truth
            '-p', 'use_sim_time:=false'])
        code = plant.wait(timeout=RUN_TIMEOUT)
        report = (f'plant:\n{plant.text()}\nwave_generator:\n{sea.text()}\n'
                  f'controller:\n{controller.text()}')
        assert code is not None, f'the plant did not end within {RUN_TIMEOUT} s\n{report}'
        assert code == 0, report
        return run_counts(plant), report, load_scenario(path).control_periods
    finally:
        cleanup(plant, sea, controller)


@pytest.mark.parametrize('discovery', DISCOVERY.values(), ids=DISCOVERY.keys())
def test_loop_closes_across_namespaces(netns, tmp_path, discovery):
    counts, report, periods = run_loop(netns, tmp_path, discovery,
                                       command_timeout=LOOP_COMMAND_TIMEOUT)
    assert periods == 200
    assert counts['periods'] == periods, report
    assert counts['timeouts'] == 0, report
    assert counts['wave_timeouts'] == 0, report
    assert counts['rejected'] == 0, report
    assert counts['commands'] == periods, report


def test_loop_goes_through_b(netns, tmp_path):
    """B's link down (and a short command timeout): no command arrives, every period times out.

    The controller runs in B as before and the sea still reaches the plant inside A.
    """
    counts, report, periods = run_loop(netns, tmp_path, SUBNET,
                                       command_timeout=CUT_COMMAND_TIMEOUT, cut_link=True)
    assert counts['periods'] == periods, report
    assert counts['wave_timeouts'] == 0, report  # the sea is in A with the plant
    assert counts['commands'] == 0, report
    assert counts['timeouts'] == periods, report
