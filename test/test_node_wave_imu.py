"""wave_generator and imu_sensor as real processes exchanging real topics over DDS.

Each test runs on a ROS_DOMAIN_ID of its own with localhost-only UDP discovery (ros_env), the
test's own rclpy node lives in a context of its own on that domain, every wait is bounded and
every process started here is stopped in a finally. The nodes also run under a namespace of
their own: test processes running at the same time draw their domain IDs independently, and a
graph of another test on the same domain must not reach these topics.
"""
import itertools
import math
import os
import time
from typing import NamedTuple

import numpy as np
import pytest
import yaml

from ros_test_utils import (InProcessNode, next_domain_id, PYTHON, ros_env, RunningProcess,
                            wait_for)
from sealab_ros.core.imu_model import imu_covariance, ImuModel
from sealab_ros.core.scenario import load_scenario, scenario_path, sea_record
from sealab_ros.nodes import topics

pytestmark = pytest.mark.ros

SCENARIO = 'default'        # rescue_catamaran; mounts platform_imu, pontoon_left_imu, ...
START_TIMEOUT = 20.0        # s for a node to start and match (import, model, discovery)
WAIT = 10.0                 # s for anything else
QUIET = 1.0                 # s to watch that nothing more arrives
EXIT_TIMEOUT = 15.0         # s for a refused node to exit
BLOCKS_WANTED = 60          # real-mode blocks collected per run (0.3 s of sea at 200 Hz)


@pytest.fixture(scope='module')
def sea():
    """The default scenario's sea exactly as the generator computes it."""
    scenario = load_scenario(SCENARIO)
    model = scenario.model()
    t, u, ud, _ = sea_record(scenario, model)
    return scenario, model, t, u[:, :model.n_probes], ud[:, :model.n_probes]


class Peer(InProcessNode):
    """The test's own rclpy node on the place's domain and namespace."""

    def __init__(self, place, monkeypatch, log_dir):
        super().__init__(place.domain_id, monkeypatch, log_dir, 'test_peer',
                         namespace=place.namespace)


class Place(NamedTuple):
    """Where a test's nodes run: a DDS domain and a namespace."""

    domain_id: int
    namespace: str


_namespaces = itertools.count()


@pytest.fixture
def place():
    return Place(next_domain_id(), f'/wave_imu_test_{os.getpid()}_{next(_namespaces)}')


@pytest.fixture
def peer(place, monkeypatch, tmp_path):
    made = Peer(place, monkeypatch, tmp_path)
    yield made
    made.close()


def start(processes, place, tmp_path, node, *params):
    """Start ``python -m sealab_ros.nodes.<node>`` with ``-p`` parameters at ``place``."""
    command = [PYTHON, '-m', f'sealab_ros.nodes.{node}', '--ros-args',
               '-r', f'__ns:={place.namespace}']
    for param in params:
        command += ['-p', param]
    process = RunningProcess(command, ros_env(place.domain_id, log_dir=tmp_path))
    processes.append(process)
    return process


def expect(condition, timeout, what, process=None):
    if not wait_for(condition, timeout):
        output = f'\nnode output:\n{process.text()[-3000:]}' if process else ''
        pytest.fail(f'timed out after {timeout:g} s waiting for {what}{output}')


def block_periods(blocks, scenario, model):
    """{period: (t, eta, rate)} of received wave blocks."""
    period = scenario.control_every * scenario.internal_dt
    out = {}
    for msg in blocks:
        t, eta, rate = topics.parse_wave_block(msg, model.n_probes)
        out[int(round(t[0] / period))] = (t, eta, rate)
    return out


def block_data(blocks):
    """{first sample time: the message's raw data} of received wave blocks."""
    return {msg.data[0]: list(msg.data) for msg in blocks}


def stop_cleanly(process):
    process.signal(2)  # SIGINT
    return process.wait(WAIT)


# -- wave_generator ----------------------------------------------------------------------------

@pytest.mark.parametrize('name', ['default', 'fridsma_regular_head', 'rescue_impact_large_heave',
                                  'sealab_cruise'])
def test_probe_effort_is_the_earth_fixed_velocity_of_the_ramped_surface(name):
    from sealab_ros.nodes.wave_generator import earth_fixed_rate
    scenario = load_scenario(name)
    model = scenario.model()
    t, u, ud, field = sea_record(scenario, model)
    vertical = earth_fixed_rate(scenario, model, t, field)
    rate = ud[:, :model.n_probes]
    assert vertical.shape == rate.shape and np.all(np.isfinite(vertical))
    if not hasattr(field, 'vertical_velocity'):  # impact inputs: prescribed earth-fixed motion
        assert np.array_equal(vertical, rate)
        return
    ramped = t < scenario.ramp_time
    assert np.array_equal(vertical[~ramped], field.vertical_velocity[~ramped])
    # Outside the ramp a probe moving at U sees the earth-fixed rate plus U times the slope,
    # and an earth_fixed probe (the Fridsma strips) carries the earth-fixed rate itself.
    seen = vertical + np.where(model.probe_earth_fixed, 0.0,
                               model.reference_speed * field.slope_x)
    assert np.allclose(seen[~ramped], rate[~ramped], rtol=0.0, atol=1e-9)
    assert model.probe_earth_fixed.any() == (name == 'fridsma_regular_head')
    assert vertical[0].tolist() == [0.0] * model.n_probes  # starts from a flat sea at rest


def run_real_mode(peer, processes, place, tmp_path, label):
    """Collect BLOCKS_WANTED blocks and the probe messages from one real-mode run."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from sealab_ros.nodes.common import RELIABLE_QOS, SENSOR_QOS
    blocks = peer.listen(Float64MultiArray, topics.WAVE_BLOCK, RELIABLE_QOS)
    probes = peer.listen(JointState, topics.WAVE_PROBES, SENSOR_QOS)
    with peer.lock:
        blocks.clear()
        probes.clear()
    node = start(processes, place, tmp_path, 'wave_generator', f'scenario:={SCENARIO}',
                 'time_mode:=real')
    expect(lambda: peer.count(topics.WAVE_BLOCK) >= BLOCKS_WANTED, START_TIMEOUT,
           f'{BLOCKS_WANTED} wave blocks ({label})', node)
    assert stop_cleanly(node) == 0, node.text()
    return peer.messages(topics.WAVE_BLOCK), peer.messages(topics.WAVE_PROBES)


def test_real_mode_blocks_are_the_sea_record_and_seeded(peer, processes, place, tmp_path,
                                                        sea):
    scenario, model, t, eta, rate = sea
    m = scenario.control_every
    first_blocks, probes = run_real_mode(peer, processes, place, tmp_path, 'first run')
    periods = block_periods(first_blocks, scenario, model)
    assert len(periods) == len(first_blocks), 'a period was published twice'
    received = sorted(periods)
    # It waits for a subscriber, so period 0 is not lost; then one block per period in order.
    assert received == list(range(len(received)))
    for p, (tb, eb, rb) in periods.items():
        rows = slice(p * m, p * m + m + 1)
        assert len(tb) == m + 1
        assert np.array_equal(tb, t[rows]) and np.array_equal(eb, eta[rows]) \
            and np.array_equal(rb, rate[rows]), f'period {p} differs from sea_record'
    assert np.any(np.abs(np.concatenate([periods[p][1] for p in received])) > 0)

    # Probes: output-rate samples of the same sea (best effort: check what arrived).
    assert probes, 'no waves/probes message arrived'
    for msg in probes:
        assert list(msg.name) == model.probe_names
        k = int(round(topics.stamp_ns(msg.header.stamp) / (scenario.internal_dt * 1e9)))
        assert k % scenario.output_every == 0
        assert msg.header.stamp == topics.to_stamp(t[k])
        assert np.array_equal(msg.position, eta[k]) and np.array_equal(msg.velocity, rate[k])
        # Zero speed: the earth-fixed surface velocity is the rate seen at the probe.
        assert model.reference_speed == 0.0
        assert np.allclose(msg.effort, rate[k], rtol=0.0, atol=1e-12)

    second_blocks, _ = run_real_mode(peer, processes, place, tmp_path, 'second run')
    again = block_periods(second_blocks, scenario, model)
    assert sorted(again) == list(range(len(again)))
    first_data, second_data = block_data(first_blocks), block_data(second_blocks)
    common = sorted(set(first_data) & set(second_data))
    assert len(common) >= BLOCKS_WANTED
    for start_time in common:
        assert first_data[start_time] == second_data[start_time], \
            f'the block starting at {start_time} s differs between two runs'


def test_lockstep_waits_for_a_subscriber_then_for_the_clock(peer, processes, place, tmp_path,
                                                            sea):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from sealab_ros.nodes.common import CLOCK_QOS, RELIABLE_QOS
    scenario, model, t, eta, _ = sea
    lead = 8
    node = start(processes, place, tmp_path, 'wave_generator', f'scenario:={SCENARIO}',
                 'time_mode:=lockstep', f'lead_periods:={lead}')
    expect(lambda: node.wait_for_output('waiting for a subscriber', 0.0), START_TIMEOUT,
           'the generator to start', node)
    # The plant may start later: nothing is lost while nobody listens.
    clock = peer.node.create_publisher(Clock, topics.CLOCK, CLOCK_QOS)
    expect(lambda: clock.get_subscription_count() > 0, START_TIMEOUT,
           'the generator to subscribe to clock', node)
    blocks = peer.listen(Float64MultiArray, topics.WAVE_BLOCK, RELIABLE_QOS)
    expect(lambda: peer.count(topics.WAVE_BLOCK) >= lead, WAIT, f'the first {lead} blocks', node)
    time.sleep(QUIET)
    assert sorted(block_periods(peer.messages(topics.WAVE_BLOCK), scenario, model)) == \
        list(range(lead)), 'without a clock only the first lead periods are published'

    p = 25
    period = scenario.control_every * scenario.internal_dt

    def clock_at_p():
        clock.publish(Clock(clock=topics.to_stamp(p * period)))  # best effort: repeat
        return peer.count(topics.WAVE_BLOCK) >= p + lead
    expect(clock_at_p, WAIT, f'blocks up to period {p + lead - 1}', node)
    time.sleep(QUIET)
    periods = block_periods(peer.messages(topics.WAVE_BLOCK), scenario, model)
    assert sorted(periods) == list(range(p + lead)) and len(blocks) == p + lead
    m = scenario.control_every
    last = p + lead - 1
    assert np.array_equal(periods[last][1], eta[last * m:last * m + m + 1])
    # A clock going back withdraws nothing and publishes nothing.
    clock.publish(Clock(clock=topics.to_stamp(3 * period)))
    time.sleep(QUIET)
    assert peer.count(topics.WAVE_BLOCK) == p + lead
    assert stop_cleanly(node) == 0, node.text()


def test_after_the_last_period_it_keeps_running_and_publishes_nothing(
        peer, processes, place, tmp_path):
    from std_msgs.msg import Float64MultiArray
    from sealab_ros.nodes.common import RELIABLE_QOS
    with open(scenario_path(SCENARIO)) as handle:
        raw = yaml.safe_load(handle)
    raw.update(duration=0.05, ramp_time=0.02)  # 10 periods of 5 ms
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(raw))
    scenario = load_scenario(str(path))
    model = scenario.model()
    t, u, _, _ = sea_record(scenario, model)
    peer.listen(Float64MultiArray, topics.WAVE_BLOCK, RELIABLE_QOS)
    node = start(processes, place, tmp_path, 'wave_generator', f'scenario:={path}',
                 'time_mode:=lockstep', 'lead_periods:=20')
    expect(lambda: node.wait_for_output('published all 10 periods', 0.0), START_TIMEOUT,
           'the generator to publish the whole run', node)
    time.sleep(QUIET)
    periods = block_periods(peer.messages(topics.WAVE_BLOCK), scenario, model)
    assert sorted(periods) == list(range(10))
    assert np.array_equal(periods[9][1], u[45:51, :model.n_probes])  # ends on the last sample
    assert node.wait(0.0) is None, 'the generator must keep running until the run ends'
    assert stop_cleanly(node) == 0, node.text()


# -- imu_sensor --------------------------------------------------------------------------------

def truth_messages(mount, n, period, nan_at=()):
    """Truth Imu messages stamped k * period, with NaN in the samples ``nan_at``."""
    from sensor_msgs.msg import Imu
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        msg = Imu()
        msg.header.stamp = topics.to_stamp(k * period)
        msg.header.frame_id = mount
        f = rng.normal(0.0, 1.0, 3) + (0.0, 0.0, 9.80665)
        w = rng.normal(0.0, 0.2, 3)
        if k in nan_at:
            f[1] = math.nan
        msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = f
        msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = w
        msg.orientation_covariance[0] = -1.0
        out.append(msg)
    return out


def vec(v):
    return [v.x, v.y, v.z]


#: Truth samples at most sent one at a time before the first measurement comes back.
WARMUP_MAX = 40


def exchange(peer, processes, place, tmp_path, mount, params, n, nan_at=(), absurd_at=(),
             repeat_at=()):
    """Start imu_sensor, publish n truth messages, return (sent, received, process, warm-up).

    The samples ``nan_at`` carry a NaN, ``absurd_at`` a finite 1e300 m/s^2 and ``repeat_at``
    the stamp of the sample before (each must follow an accepted one): all to be refused.

    Discovery is not symmetric: this listener can see the node's publisher before that
    publisher has matched the listener, and a reliable volatile sample written meanwhile is
    never delivered. So warm-up truth samples go one at a time until a measurement comes back
    (the truth publisher's own match is checked on its side, so the node has them all); the n
    test samples follow. ``warm-up`` is the list of those samples (the node's seeded stream
    began with them); ``received`` holds the measurements of the test samples only.
    """
    from sensor_msgs.msg import Imu
    from sealab_ros.nodes.common import RELIABLE_QOS
    scenario = load_scenario(SCENARIO)
    node = start(processes, place, tmp_path, 'imu_sensor', f'scenario:={SCENARIO}',
                 f'mount:={mount}', *params)
    measured = topics.imu_measured(mount)
    peer.listen(Imu, measured, RELIABLE_QOS)
    truth = peer.node.create_publisher(Imu, topics.imu_truth(mount), RELIABLE_QOS)
    expect(lambda: truth.get_subscription_count() > 0, START_TIMEOUT,
           'imu_sensor to subscribe to the truth', node)
    expect(lambda: peer.node.count_publishers(measured) > 0, WAIT,
           'imu_sensor to publish', node)
    stream = truth_messages(mount, WARMUP_MAX + n, 1.0 / scenario.control_rate)
    warm = 0
    while warm < WARMUP_MAX and peer.count(measured) == 0:
        truth.publish(stream[warm])
        warm += 1
        wait_for(lambda: peer.count(measured) > 0, 0.25)
    expect(lambda: peer.count(measured) > 0, WAIT, 'a first measurement', node)
    sent = stream[warm:warm + n]
    for k in nan_at:
        sent[k].linear_acceleration.y = math.nan
    for k in absurd_at:
        sent[k].linear_acceleration.z = 1e300
    for k in repeat_at:
        sent[k].header.stamp = sent[k - 1].header.stamp
    for msg in sent:
        truth.publish(msg)
    first = topics.stamp_ns(sent[0].header.stamp)

    def received():
        return [m for m in peer.messages(measured) if topics.stamp_ns(m.header.stamp) >= first]
    expected = n - len(nan_at) - len(absurd_at) - len(repeat_at)
    expect(lambda: len(received()) >= expected, WAIT, f'{expected} measurements', node)
    return sent, received(), node, stream[:warm]


def test_ideal_imu_passes_the_truth_through(peer, processes, place, tmp_path):
    mount = 'platform_imu'
    sent, got, node, _ = exchange(peer, processes, place, tmp_path, mount, ['preset:=ideal'],
                                  30)
    assert len(got) == len(sent)
    for truth, measured in zip(sent, got):
        assert measured.header.stamp == truth.header.stamp
        assert measured.header.frame_id == mount
        assert vec(measured.linear_acceleration) == vec(truth.linear_acceleration)
        assert vec(measured.angular_velocity) == vec(truth.angular_velocity)
        assert measured.orientation_covariance[0] == -1.0
        # The ideal model has no noise: all-zero covariance ('unknown' to sensor_msgs readers).
        assert not np.any(measured.linear_acceleration_covariance)
        assert not np.any(measured.angular_velocity_covariance)
    assert stop_cleanly(node) == 0, node.text()


def test_mems_imu_is_seeded_filled_and_rejects_nan_absurd_and_repeated_samples(
        peer, processes, place, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sealab_ros.nodes.common import DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC
    scenario = load_scenario(SCENARIO)
    mounts = scenario.model().mount_names
    mount = 'pontoon_left_imu'
    peer.listen(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
    n, nan_at, absurd_at, repeat_at = 40, (17,), (23,), (30,)
    sent, got, node, warm = exchange(peer, processes, place, tmp_path, mount,
                                     ['preset:=mems_16g'], n, nan_at, absurd_at, repeat_at)
    refused = set(nan_at) | set(absurd_at) | set(repeat_at)
    valid = [msg for k, msg in enumerate(sent) if k not in refused]
    assert len(got) == len(valid), 'a refused sample was passed on'
    assert [m.header.stamp for m in got] == [m.header.stamp for m in valid]
    # Default seed: scenario seed * 1000 + index of the mount; the same stream offline (it
    # began with the warm-up samples).
    rate = scenario.control_rate
    model = ImuModel.preset('mems_16g', input_rate_hz=rate, output_rate_hz=rate,
                            seed=scenario.seed * 1000 + mounts.index(mount))
    fed = warm + valid
    offline = model.simulate([vec(m.linear_acceleration) for m in fed],
                             [vec(m.angular_velocity) for m in fed])
    measured_f = np.array([vec(m.linear_acceleration) for m in got])
    measured_w = np.array([vec(m.angular_velocity) for m in got])
    assert np.array_equal(measured_f, offline.accel[len(warm):]) and \
        np.array_equal(measured_w, offline.gyro[len(warm):])
    assert not np.array_equal(measured_f, [vec(m.linear_acceleration) for m in valid])
    covariance = imu_covariance(model)
    for msg in got:
        assert msg.header.frame_id == mount and msg.orientation_covariance[0] == -1.0
        assert list(msg.linear_acceleration_covariance) == covariance.linear_acceleration
        assert list(msg.angular_velocity_covariance) == covariance.angular_velocity
        assert msg.linear_acceleration_covariance[0] > 0 and \
            msg.angular_velocity_covariance[8] > 0

    def report_of_all():
        for array in reversed(peer.messages(DIAGNOSTICS_TOPIC)):
            for status in array.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.hardware_id == f'{place.namespace}/imu_sensor' and \
                        values.get('received') == str(len(warm) + n):
                    return status
        return None
    expect(report_of_all, WAIT, f'a /diagnostics report with received = {len(warm) + n}',
           node)
    status = report_of_all()
    values = {kv.key: kv.value for kv in status.values}
    assert values['rejected'] == str(len(refused)) and values['out_of_order'] == '1' and \
        values['published'] == str(len(warm) + n - len(refused))
    assert values['mount'] == mount and values['preset'] == 'mems_16g'
    assert stop_cleanly(node) == 0, node.text()


# -- refused parameters ------------------------------------------------------------------------

REFUSED = [
    ('imu_sensor', ['mount:=mast_imu'],
     "parameter mount = 'mast_imu': must be one of 'platform_imu', 'pontoon_left_imu', "
     "'pontoon_right_imu'"),
    ('imu_sensor', ['mount:=platform_imu', 'preset:=perfect'], 'parameter preset'),
    ('wave_generator', ['lead_periods:=0'], 'parameter lead_periods = 0'),
    ('displacement_estimator', ["mounts:=['pontoon_left_imu', 'pontoon_right_imu']",
                                "names:=['', 'right']"],
     'parameter names = '),
    ('displacement_estimator', ['lowpass_hz:=1000000000.0'],
     'displacement_estimator: parameter lowpass_hz = 1000000000.0: '),
]


@pytest.mark.parametrize('node, params, message', REFUSED,
                         ids=[f'{n}-{p[-1]}' for n, p, _ in REFUSED])
def test_bad_parameter_exits_2_with_one_line(processes, place, tmp_path, node, params,
                                             message):
    process = start(processes, place, tmp_path, node, f'scenario:={SCENARIO}', *params)
    assert process.wait(EXIT_TIMEOUT) == 2
    errors = [line for line in process.lines('err') if line.strip()]
    assert len(errors) == 1 and message in errors[0], process.text()


def test_unknown_scenario_exits_2(processes, place, tmp_path):
    process = start(processes, place, tmp_path, 'wave_generator', 'scenario:=no_such_sea')
    assert process.wait(EXIT_TIMEOUT) == 2
    err = process.text('err')
    # Named as the node's parameter, with the file it looked for.
    assert "wave_generator: parameter scenario = 'no_such_sea': no such scenario file (" in err, \
        err
