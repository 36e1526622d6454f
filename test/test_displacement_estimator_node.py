"""displacement_estimator and the plant's plant/drive input, as processes over DDS.

This test plays the IMUs (pontoon heave accelerations, with bad samples spliced in), the sea
and the damper controller. The estimator's output is remapped onto the driven plant's
``plant/drive`` (the measured-in wiring of the graph), so one run checks: the node emits what
the core StampedDisplacement emits, when it emits it (its latency), with the stamps of the
samples; refusals and gaps are counted in /diagnostics; the plant rejects names that are not
driven dofs; and in lockstep the driven plant's platform equals the offline core run driven by
the same displacements, to the bit.
"""
import os
import sys
import threading

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
import yaml

from ros_test_utils import (REPO_ROOT, RunningProcess, next_domain_id, ros_env, use_dds_env,
                            wait_for)
from sealab_ros.core import measured_in as mi
from sealab_ros.core.displacement_stream import StampedDisplacement, StampedOutput
from sealab_ros.core.scenario import load_scenario, scenario_path, sea_record
from sealab_ros.core.simulate import simulate
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import CLOCK_QOS, DIAGNOSTICS_QOS, RELIABLE_QOS

pytestmark = pytest.mark.ros
WAVE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=500, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DURATION = 4.0
WINDOW_S, HOP_S = 2.0, 0.25      # short windows keep the run short: latency 1.125 s
CHUNK = 100                       # samples per mount between latency checks
MOUNTS = ('pontoon_left_imu', 'pontoon_right_imu', 'platform_imu')
NAMES = ('pontoon_left.heave', 'pontoon_right.heave', 'platform_imu')   # last: not a dof
LEAD = 20                         # wave blocks ahead of the clock
WAIT = 20.0                       # s, bound of every wait (the machine is shared)


def driven_scenario(tmp_path):
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    raw.update(vessel='rescue_catamaran:driven_pontoons', duration=DURATION, ramp_time=0.3)
    path = os.path.join(tmp_path, 'driven.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


def imu_sequences(n, period_ns):
    """(stamps, values) per mount: clean heave, bad samples spliced in, and a gap."""
    t = np.arange(n) * period_ns * 1e-9
    w = 2 * np.pi * 0.8
    seq = {}
    for j, mount in enumerate(MOUNTS):
        a = 9.80665 - w ** 2 * (0.2 + 0.05 * j) * np.sin(w * t + j)
        seq[mount] = (list(np.arange(n) * period_ns), list(a))
    stamps, values = seq['pontoon_left_imu']
    k = 401     # duplicate, late, off the grid, NaN: all refused, none may change the output
    stamps[k:k] = [stamps[k - 1], stamps[k - 3], stamps[k - 1] + period_ns // 2, stamps[k]]
    values[k:k] = [1e3, 1e3, 1e3, float('nan')]
    stamps, values = seq['platform_imu']
    # Three samples lost at 500; the record still ends on the last period's stamp.
    seq['platform_imu'] = (stamps[:500] + stamps[503:], values[:500] + values[503:])
    return seq


def probe(harness, node, key):
    """A node's live diagnostics figure as the harness last heard it (0 before)."""
    return int(harness.diagnostics.get(f'{node}: counters', {}).get(key, 0))


class Harness:
    """IMUs, sea and controller in one in-test node."""

    def __init__(self, scenario, model):
        self.scenario = scenario
        self.model = model
        self.t, self.u, self.ud, _ = sea_record(scenario, model)
        self.m = scenario.control_every
        self.node = rclpy.create_node('estimator_harness')
        # Deep history: a burst of samples must not overwrite unacknowledged ones.
        self.imu = {m: self.node.create_publisher(Imu, topics.imu_measured(m),
                                                  topics.DISPLACEMENT_QOS) for m in MOUNTS}
        self.blocks = self.node.create_publisher(Float64MultiArray, topics.WAVE_BLOCK, WAVE_QOS)
        self.commands = self.node.create_publisher(JointState, topics.DAMPER_COMMAND,
                                                   RELIABLE_QOS)
        self.lock = threading.Lock()
        self.sent = 0
        self.sea_started = False
        self.period_ns = int(round(self.m * scenario.internal_dt * 1e9))
        self.node.create_subscription(Clock, topics.CLOCK, self.on_clock, CLOCK_QOS)
        self.drive = {name: [] for name in NAMES}
        self.odom = []
        self.diagnostics = {}
        self.drive_sub = self.node.create_subscription(
            JointState, topics.PLANT_DRIVE, self.on_drive, topics.DISPLACEMENT_QOS)
        self.node.create_subscription(Odometry, topics.body_odom('platform'), self.odom.append,
                                      RELIABLE_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics,
                                      DIAGNOSTICS_QOS)
        for mount in model.mount_names:       # the plant starts when its sensors are heard
            self.node.create_subscription(Imu, topics.imu_truth(mount), self.on_truth,
                                          RELIABLE_QOS)

    def on_drive(self, msg):
        with self.lock:
            self.drive[msg.name[0]].append(
                (topics.stamp_ns(msg.header.stamp), msg.position[0], msg.velocity[0]))

    def on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def on_truth(self, msg):
        if msg.header.frame_id == 'platform_imu':
            self.commands.publish(topics.joint_state(
                msg.header.stamp, self.model.suspension_names, effort=self.model.sus_c))

    def publish_blocks(self, upto):
        # A few periods ahead of the clock, as the wave generator: the writer keeps 500.
        n_p = self.model.n_probes
        with self.lock:
            while self.sent <= min(upto, self.scenario.control_periods - 1):
                rows = slice(self.sent * self.m, self.sent * self.m + self.m + 1)
                self.blocks.publish(topics.wave_block_message(
                    self.t[rows], self.u[rows, :n_p], self.ud[rows, :n_p]))
                self.sent += 1

    def on_clock(self, msg):
        if self.sea_started:
            self.publish_blocks(topics.period_index(msg.clock, self.period_ns) + LEAD)

    def publish_imu(self, mount, stamp_ns, value):
        msg = Imu()
        msg.header.stamp = Time(sec=stamp_ns // topics.NS_PER_S,
                                nanosec=stamp_ns % topics.NS_PER_S)
        msg.header.frame_id = mount
        msg.linear_acceleration.z = float(value)
        self.imu[mount].publish(msg)

    def count(self, name):
        with self.lock:
            return len(self.drive[name])


def test_estimator_feeds_the_driven_plant(tmp_path, monkeypatch):
    path = driven_scenario(tmp_path)
    scenario = load_scenario(path)
    model = scenario.model()
    assert model.input_labels[-2:] == ['driven:pontoon_left.heave', 'driven:pontoon_right.heave']
    period_ns = int(round(scenario.control_every * scenario.internal_dt * 1e9))
    n = scenario.control_periods
    sequences = imu_sequences(n, period_ns)
    env = ros_env(next_domain_id())
    use_dds_env(monkeypatch, env)
    rclpy.init()
    harness = Harness(scenario, model)
    executor = SingleThreadedExecutor()
    executor.add_node(harness.node)
    threading.Thread(target=executor.spin, daemon=True).start()
    estimator = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.displacement_estimator', '--ros-args',
         '-p', f'scenario:={path}', '-p', f'mounts:={list(MOUNTS)}', '-p',
         f'names:={list(NAMES)}', '-p', f'window_s:={WINDOW_S}', '-p', f'hop_s:={HOP_S}',
         '-r', f'{topics.DISPLACEMENT}:={topics.PLANT_DRIVE}'], env=env, cwd=REPO_ROOT)
    plant = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '-p',
         f'scenario:={path}', '-p', 'time_mode:=lockstep', '-p', 'command_timeout:=20.0',
         '-p', 'wave_timeout:=60.0', '-p', 'drive_timeout:=10.0'], env=env, cwd=REPO_ROOT)
    # What the node must emit, sample for sample: the core fed the same sequences.
    cores = {m: StampedDisplacement(scenario.control_rate, window_s=WINDOW_S, hop_s=HOP_S)
             for m in MOUNTS}
    expected = {m: [] for m in MOUNTS}
    try:
        assert wait_for(lambda: all(p.get_subscription_count() > 0
                                    for p in harness.imu.values()), WAIT), estimator.text()
        assert wait_for(lambda: harness.blocks.get_subscription_count() > 0, WAIT), plant.text()
        # Both directions matched (a writer can see a reader before the reader sees it).
        assert wait_for(lambda: harness.drive_sub.get_publisher_count() > 0, WAIT)
        assert wait_for(lambda: 'displacement_estimator: counters' in harness.diagnostics, WAIT)
        # The plant's reader matched at both ends of plant/drive (volatile: a burst sent
        # before the match never reaches it, and the plant then holds the drive at zero).
        assert wait_for(lambda: probe(harness, 'displacement_estimator', 'subscribers') >= 2,
                        WAIT), harness.diagnostics
        assert wait_for(lambda: probe(harness, 'vessel_plant', 'drive_publishers') >= 1,
                        WAIT), harness.diagnostics
        end_ns = (n - 1) * period_ns
        longest = max(len(s[0]) for s in sequences.values())
        for start in range(0, longest, CHUNK):
            for mount, name in zip(MOUNTS, NAMES):
                stamps, values = sequences[mount]
                for stamp, value in zip(stamps[start:start + CHUNK], values[start:start + CHUNK]):
                    harness.publish_imu(mount, int(stamp), value)
                    _, out = cores[mount].push(int(stamp), value)
                    if stamp >= end_ns:              # the node ends the record there
                        out = StampedOutput(*(np.concatenate(parts) for parts in zip(
                            out, cores[mount].flush())))
                    expected[mount].extend(zip(out.stamps_ns.tolist(), out.displacement,
                                               out.velocity))
            # Latency at topic level: what has come out is exactly what the core let out.
            for mount, name in zip(MOUNTS, NAMES):
                want = len(expected[mount])
                assert wait_for(lambda: harness.count(name) >= want, WAIT), (
                    name, want, harness.count(name), harness.diagnostics, estimator.text())
                assert harness.count(name) == want, estimator.text()
        # Only now the sea: the plant waits for it, so no drive sample is late for it.
        harness.sea_started = True
        harness.publish_blocks(LEAD)
        assert plant.wait(timeout=90.0) == 0, plant.text()
        assert wait_for(lambda: int(harness.diagnostics.get(
            'displacement_estimator: counters', {}).get('published', 0)) == sum(
                len(v) for v in expected.values()), WAIT)
    finally:
        plant.cleanup()
        estimator.cleanup()
        executor.shutdown()
        harness.node.destroy_node()
        rclpy.try_shutdown()

    for mount, name in zip(MOUNTS, NAMES):
        got = harness.drive[name]
        want = expected[mount]
        assert [s for s, _, _ in got] == [s for s, _, _ in want]    # the samples' own stamps
        np.testing.assert_array_equal(np.array(got)[:, 1:], np.array(want)[:, 1:])
    assert [s for s, _, _ in harness.drive['pontoon_left.heave']] == list(
        np.arange(n) * period_ns)
    assert len(harness.drive['platform_imu']) == n - 3
    diag = harness.diagnostics['displacement_estimator: counters']
    assert (diag['rejected'], diag['out_of_order'], diag['off_grid'], diag['nonfinite']) == (
        '4', '2', '1', '1')
    assert (diag['gaps'], diag['segments'], diag['dropped']) == ('1', '4', '0')
    assert float(diag['latency_s']) == pytest.approx(cores[MOUNTS[0]].latency_s) == 1.125
    plant_log = plant.text()
    assert 'drive sample rejected' in plant_log and "'platform_imu'" in plant_log

    # The driven plant against the offline core with the same displacements in. The last
    # period has no end sample (the plant held it after drive_timeout): compared up to it.
    disp = {name: np.array(harness.drive[name]) for name in NAMES[:2]}
    x = np.column_stack([disp[name][:, 1] for name in NAMES[:2]])
    v = np.column_stack([disp[name][:, 2] for name in NAMES[:2]])
    m = scenario.control_every
    u, ud = harness.u[:(n - 1) * m + 1].copy(), harness.ud[:(n - 1) * m + 1].copy()
    u[:, model.n_probes:], ud[:, model.n_probes:] = mi.drive_record(x, v, m)
    result = simulate(model, harness.t[:u.shape[0]], u, ud, dt=scenario.internal_dt,
                      controller=lambda t, state, s: model.sus_c, control_every=m)
    kin = model.point_kinematics('platform', model.spec.body('platform').cg)
    offline_z = result.q @ kin.vertical_q
    odom = [msg for msg in harness.odom
            if topics.stamp_ns(msg.header.stamp) <= (n - 1) * period_ns]
    idx = [int(round(topics.stamp_ns(msg.header.stamp) / (scenario.internal_dt * 1e9)))
           for msg in odom]
    node_z = np.array([msg.pose.pose.position.z for msg in odom])
    assert len(odom) >= n // 2
    assert np.array_equal(node_z, offline_z[idx])
    assert np.std(node_z) > 1e-3                     # the pontoons did drive the platform
