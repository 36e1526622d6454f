"""vessel_plant as a process, driven over DDS by this test acting as sea and controller.

The truth it publishes in lockstep equals the offline core run of the same scenario to the bit:
the node is a thin wrapper over the core.
"""
import os
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
import yaml
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from ros_test_utils import (REPO_ROOT, RunningProcess, next_domain_id, ros_env, use_dds_env,
                            wait_for)
from sealab_ros.core.scenario import load_scenario, scenario_path, sea_record
from sealab_ros.core.simulate import simulate
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import CLOCK_QOS, RELIABLE_QOS

pytestmark = pytest.mark.ros
WAVE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=500, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def short_scenario(tmp_path, duration=1.0):
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    raw.update(duration=duration, ramp_time=0.3)
    path = os.path.join(tmp_path, 'plant.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


class SeaAndController:
    """In-test node: feeds wave blocks ahead of the clock and answers every period's sensors."""

    def __init__(self, scenario, damping, lead=20):
        self.scenario = scenario
        self.model = scenario.model()
        self.t, self.u, self.ud, _ = sea_record(scenario, self.model)
        self.m = scenario.control_every
        self.damping = damping
        self.lead = lead
        self.node = rclpy.create_node('sea_and_controller')
        self.blocks = self.node.create_publisher(Float64MultiArray, topics.WAVE_BLOCK, WAVE_QOS)
        self.commands = self.node.create_publisher(JointState, topics.DAMPER_COMMAND,
                                                   RELIABLE_QOS)
        self.sent = 0
        self.odom = []
        self.imu = []
        self.node.create_subscription(Clock, topics.CLOCK, self.on_clock, CLOCK_QOS)
        self.node.create_subscription(Odometry, topics.body_odom('platform'),
                                      self.odom.append, RELIABLE_QOS)
        self.node.create_subscription(Imu, topics.imu_truth('platform_imu'),
                                      self.on_imu, RELIABLE_QOS)

    def publish_blocks(self, upto):
        n_p = self.model.n_probes
        last = self.scenario.control_periods
        while self.sent <= min(upto, last - 1):
            k = self.sent * self.m
            rows = slice(k, k + self.m + 1)
            self.blocks.publish(topics.wave_block_message(
                self.t[rows], self.u[rows, :n_p], self.ud[rows, :n_p]))
            self.sent += 1

    def on_clock(self, msg):
        period = topics.period_index(msg.clock, int(round(self.m * self.scenario.internal_dt
                                                          * 1e9)))
        self.publish_blocks(period + self.lead)

    def on_imu(self, msg):
        # Answer every period (the imu truth is published once per period, stamped t_p).
        self.imu.append(msg)
        period = topics.period_index(msg.header.stamp, int(round(
            self.m * self.scenario.internal_dt * 1e9)))
        effort = self.damping(period) if callable(self.damping) else self.damping
        self.commands.publish(topics.joint_state(msg.header.stamp, self.model.suspension_names,
                                                 effort=effort))


def run_lockstep_plant(monkeypatch, path, make_helper, plant_args=(), late=None):
    """Run the plant in lockstep on scenario ``path`` to its end, against the in-test node
    that ``make_helper()`` builds once rclpy is up on a domain of its own; returns (helper,
    the plant's RunningProcess, exited 0). ``late``: (seconds, make_node) builds a second
    in-test node that long after the plant started, spun with the helper."""
    env = ros_env(next_domain_id())
    use_dds_env(monkeypatch, env)
    rclpy.init()
    helper = make_helper()
    executor = SingleThreadedExecutor()
    executor.add_node(helper.node)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    plant = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args',
         '-p', f'scenario:={path}', '-p', 'time_mode:=lockstep', '-p', 'command_timeout:=20.0',
         # the helper reads this mount's truth; the scenario's others have no reader here
         '-p', "loop_imus:=['platform_imu']", *plant_args],
        env=env, cwd=REPO_ROOT)
    late_node = None
    try:
        assert wait_for(lambda: helper.blocks.get_subscription_count() > 0, 30.0)
        helper.publish_blocks(helper.lead)
        if late is not None:
            time.sleep(late[0])
            late_node = late[1]()
            executor.add_node(late_node.node)
        assert plant.wait(timeout=90.0) == 0, plant.text()
        time.sleep(0.5)
    finally:
        plant.cleanup()
        executor.shutdown()
        helper.node.destroy_node()
        if late_node is not None:
            late_node.node.destroy_node()
        rclpy.try_shutdown()
    return helper, plant


def test_plant_in_lockstep_equals_offline_core_run(tmp_path, monkeypatch):
    """Bit for bit, with a switching command that the dampers reach through their lag."""
    from sealab_ros.core.damper_laws import DamperActuator
    path = short_scenario(tmp_path)
    scenario = load_scenario(path)
    model = scenario.model()

    def schedule(period):   # soft and hard in turn, 10 periods each
        return np.where((period // 10) % 2 == 0, model.sus_c_min, model.sus_c_max)
    helper, _ = run_lockstep_plant(monkeypatch, path,
                                   lambda: SeaAndController(scenario, schedule))
    periods = scenario.control_periods
    assert len(helper.imu) == periods
    assert len(helper.odom) == periods // 2
    # Offline: the same core, the same blocks, the same command per period through the same
    # damper lag (the vessel file's damper_bandwidth_hz).
    period_s = scenario.control_every * scenario.internal_dt

    def offline(lag):
        actuator = DamperActuator(bandwidth_hz=model.sus_bandwidth_hz, c_min=model.sus_c_min,
                                  c_max=model.sus_c_max, c0=model.sus_c.copy())

        def controller(t, x, s):
            command = schedule(int(round(t / period_s)))
            return actuator.hold(command, period_s) if lag else command
        result = simulate(model, helper.t, helper.u, helper.ud, dt=scenario.internal_dt,
                          controller=controller, control_every=scenario.control_every)
        kin = model.point_kinematics('platform', model.spec.body('platform').cg)
        return result.q @ kin.vertical_q
    idx = [int(round(topics.stamp_ns(m.header.stamp) / (scenario.internal_dt * 1e9)))
           for m in helper.odom]
    node_z = np.array([m.pose.pose.position.z for m in helper.odom])
    assert np.array_equal(node_z, offline(lag=True)[idx])
    assert not np.allclose(node_z, offline(lag=False)[idx], rtol=0, atol=1e-9)
    assert np.std(node_z) > 1e-4


class LateStrokeReader:
    """In-test node named as a graph's estimator, subscribing to the stroke sensors late."""

    def __init__(self):
        self.node = rclpy.create_node('late_estimator')
        self.stamps = []
        self.node.create_subscription(
            JointState, topics.STROKE_SENSORS,
            lambda msg: self.stamps.append(topics.stamp_ns(msg.header.stamp)), RELIABLE_QOS)


def test_lockstep_start_waits_for_the_loop_readers(tmp_path, monkeypatch):
    """A reader named in loop_readers that subscribes 3 s after everything else still gets
    every period's stroke reading from t = 0: the plant's t = 0 waited for it (a graph's
    estimator that came up late had the first stamps answered by the controller's stale
    fallback)."""
    path = short_scenario(tmp_path, duration=0.5)
    scenario = load_scenario(path)
    model = scenario.model()
    readers = []

    def make_reader():
        readers.append(LateStrokeReader())
        return readers[-1]
    helper, plant = run_lockstep_plant(
        monkeypatch, path, lambda: SeaAndController(scenario, model.sus_c.copy()),
        plant_args=('-p', "loop_readers:=['late_estimator:sensors/stroke']"),
        late=(3.0, make_reader))
    periods = scenario.control_periods
    period_ns = int(round(scenario.control_every * scenario.internal_dt * 1e9))
    assert readers[0].stamps == [k * period_ns for k in range(periods)], plant.text()
    assert len(helper.imu) == periods
    assert 'starting before' not in plant.text() and 'starting without' not in plant.text(), \
        plant.text()


class SeaAndControllerWithMischief(SeaAndController):
    """The same, plus what a broken peer sends: a wave block 2.4 ms off the period grid (with
    a 50 m sea), one for a period beyond the run, a command stamped 100 s ahead and one of
    1e300 N s/m for a period already run."""

    OFF_GRID_PERIOD, FUTURE_AT, HUGE_AT = 15, 3, 7

    def publish_blocks(self, upto):
        first = self.sent == 0
        super().publish_blocks(upto)
        if first:
            n_p, k = self.model.n_probes, self.OFF_GRID_PERIOD * self.m
            rows = slice(k, k + self.m + 1)
            self.blocks.publish(topics.wave_block_message(
                self.t[rows] + 0.0024, self.u[rows, :n_p] + 50.0, self.ud[rows, :n_p]))
            beyond = self.t[:self.m + 1] + 1000.0
            self.blocks.publish(topics.wave_block_message(
                beyond, self.u[:self.m + 1, :n_p], self.ud[:self.m + 1, :n_p]))

    def on_imu(self, msg):
        period_ns = int(round(self.m * self.scenario.internal_dt * 1e9))
        period = topics.period_index(msg.header.stamp, period_ns)
        names = self.model.suspension_names
        if period == self.FUTURE_AT:
            ahead = topics.stamp_ns(msg.header.stamp) + 100 * topics.NS_PER_S
            self.commands.publish(topics.joint_state(
                topics.to_stamp(ahead * 1e-9), names, effort=self.model.sus_c_max))
        if period == self.HUGE_AT:
            before = topics.to_stamp((period - 1) * period_ns * 1e-9)
            self.commands.publish(topics.joint_state(before, names,
                                                     effort=[1e300] * len(names)))
        super().on_imu(msg)


def test_plant_refuses_off_grid_blocks_and_future_commands_and_counts_clipped_ones(
        tmp_path, monkeypatch):
    """None of the broken peer's messages reaches the state: the run equals the offline one
    bit for bit, and the plant's counters say what it refused."""
    path = short_scenario(tmp_path)
    scenario = load_scenario(path)
    model = scenario.model()
    helper, plant = run_lockstep_plant(
        monkeypatch, path, lambda: SeaAndControllerWithMischief(scenario, model.sus_c.copy()))
    text = plant.text()
    assert "'rejected': 1," in text and "'future': 1," in text, text
    assert "'clipped_commands': 1}" in text and "'timeouts': 0," in text, text
    assert 'wave block rejected: 6 samples at 0.077400 .. 0.082400 s' in text, text
    assert 'damper command stamped 100.015 s refused' in text, text
    periods = scenario.control_periods
    assert len(helper.odom) == periods // 2
    from sealab_ros.core.damper_laws import DamperActuator
    actuator = DamperActuator(bandwidth_hz=model.sus_bandwidth_hz, c_min=model.sus_c_min,
                              c_max=model.sus_c_max, c0=model.sus_c.copy())
    period_s = scenario.control_every * scenario.internal_dt
    result = simulate(model, helper.t, helper.u, helper.ud, dt=scenario.internal_dt,
                      controller=lambda t, x, s: actuator.hold(model.sus_c, period_s),
                      control_every=scenario.control_every)
    kin = model.point_kinematics('platform', model.spec.body('platform').cg)
    idx = [int(round(topics.stamp_ns(m.header.stamp) / (scenario.internal_dt * 1e9)))
           for m in helper.odom]
    node_z = np.array([m.pose.pose.position.z for m in helper.odom])
    assert np.array_equal(node_z, (result.q @ kin.vertical_q)[idx])


def test_params_files_load_and_bad_values_stop_the_node():
    env = ros_env(next_domain_id())
    good = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '--params-file',
         os.path.join(REPO_ROOT, 'config', 'params', 'vessel_plant.yaml'), '-p',
         'duration:=0.05', '-p', 'wave_timeout:=0.01', '-p', 'command_timeout:=0.01',
         '-p', 'subscriber_timeout:=1.0'],   # alone: no loop to wait for
        env=env, cwd=REPO_ROOT)
    bad = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '--params-file',
         os.path.join(REPO_ROOT, 'config', 'params', 'bad_vessel_plant.yaml')],
        env=env, cwd=REPO_ROOT)
    unknown_mount = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '-p',
         'scenario:=default', '-p', "loop_imus:=['platform_imu', 'mast_imu']"],
        env=env, cwd=REPO_ROOT)
    bad_reader = RunningProcess(   # a domain of its own: a plant next to `good`
        [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args', '-p',
         'scenario:=default', '-p', "loop_readers:=['state_estimator']"],
        env=ros_env(next_domain_id()), cwd=REPO_ROOT)
    try:
        assert bad_reader.wait(timeout=60.0) == 2, bad_reader.text()
        err = bad_reader.text('err')
        assert "parameter loop_readers = 'state_estimator'" in err and "'node:topic'" in err, \
            err
        assert 'Traceback' not in err
        assert good.wait(timeout=60.0) == 0, good.text()
        assert "'wave_timeouts': 10" in good.text()      # ran alone: every block missing
        assert bad.wait(timeout=60.0) == 2, bad.text()
        err = bad.text('err')
        assert 'real_time_factor' in err and '-2.0' in err and 'Traceback' not in err
        assert unknown_mount.wait(timeout=60.0) == 2, unknown_mount.text()
        err = unknown_mount.text('err')
        assert "parameter loop_imus = ['mast_imu']" in err and 'platform_imu' in err, err
        assert 'Traceback' not in err
    finally:
        for process in (good, bad, unknown_mount, bad_reader):
            process.cleanup()
