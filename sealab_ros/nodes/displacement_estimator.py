"""displacement_estimator: IMU vertical acceleration to displacement, streaming (paper 002, 3.2.2).

    ros2 run sealab_ros displacement_estimator --ros-args -p scenario:=default \\
        -p "mounts:=['pontoon_left_imu', 'pontoon_right_imu']"

Subscribes ``imu/<mount>`` (sensor_msgs/Imu, the IMU nodes' measured output) for every mount and
runs the core ``StreamingDisplacement`` on ``linear_acceleration.z`` (the body z axis; small
angles), one per mount, behind the guards of ``StampedDisplacement``. Publishes
``estimate/displacement`` (sensor_msgs/JointState), one message per mount and sample:
name = [the mount's entry of ``names``], position = [displacement, m], velocity = [filtered
velocity, m/s], header.stamp = the IMU sample it refers to.

Latency: zero-phase filtering needs the future, so a sample leaves between
``trailing_margin / fs`` and ``latency_s = (trailing_margin + hop) / fs`` after it arrived
(14.5-15.5 s with the 30 s window and 1 s hop); stamp against clock shows it. The first window
also emits its leading samples, and the end of the run (the sample of the last control period
of ``duration``) flushes the rest with the record-end treatment of the offline pipeline;
samples of that mount after it are refused as ``out_of_order``.

Refused before the filters, counted in diagnostics (``rejected`` and per reason): NaN or inf
(``nonfinite``), a finite value beyond 1000 g (``out_of_range``), stamps not after the last
one (``out_of_order``), stamps less than one period later (``off_grid``). A ``gap`` (missing
samples) ends the segment: it is flushed and a new one starts with fresh filter state at 0
displacement; a segment shorter than the filters' padding is ``dropped``.
"""

from builtin_interfaces.msg import Time
import numpy as np
from sensor_msgs.msg import Imu, JointState

from sealab_ros.core import displacement as dp
from sealab_ros.core.displacement_stream import StampedDisplacement
from sealab_ros.core.errors import InputError
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import node_scenario, SealabNode
from sealab_ros.nodes.common import (Diagnostics, ParamSpec, SCENARIO_PARAMETER,
                                     declare_validated_parameters, run_node)

NODE_NAME = 'displacement_estimator'
REFUSALS = ('nonfinite', 'out_of_range', 'out_of_order', 'off_grid')
COUNTERS = ('received', 'published', 'rejected') + REFUSALS + ('gaps', 'dropped', 'segments')
WARN_COUNTERS = ('rejected', 'gaps', 'dropped')


def default_mounts(scenario, model):
    """The scenario's ``displacement.mounts``, else its IMUs on bodies other than the cabin."""
    if scenario.displacement.get('mounts'):
        return list(scenario.displacement['mounts'])
    mounts = list(scenario.imus) or list(model.mount_names)
    return [m for m in mounts if model.spec.sensor_mounts[m].body != model.spec.cabin]


class DisplacementEstimator(SealabNode):
    """Per mount: stamped IMU samples in, stamped displacement out, a fixed latency later."""

    def __init__(self):
        super().__init__(NODE_NAME)
        p = declare_validated_parameters(self, [SCENARIO_PARAMETER], warn_unknown=False)
        scenario = node_scenario(self, p['scenario'])
        model = scenario.model()
        mounts = default_mounts(scenario, model)
        if not mounts:
            raise InputError(scenario.source, 'imus', scenario.imus,
                             'has no IMU mount off the cabin: nothing to estimate')
        all_mounts = tuple(model.mount_names)
        p.update(declare_validated_parameters(self, [
            ParamSpec('mounts', mounts, 'string_array', 'IMU mounts to integrate',
                      choices=all_mounts),
        ], warn_unknown=False))
        mounts = p['mounts']
        if not mounts or len(set(mounts)) != len(mounts):
            raise InputError(f'node {self.get_fully_qualified_name()}', 'parameter mounts',
                             mounts, 'must be distinct sensor mounts, at least one')
        names = scenario.displacement.get('names') if list(
            scenario.displacement.get('mounts') or []) == list(mounts) else None
        rate = scenario.control_rate
        p.update(declare_validated_parameters(self, [
            ParamSpec('names', names or list(mounts), 'string_array',
                      'JointState name per mount (driven dof labels to feed plant/drive)'),
            ParamSpec('sample_rate', rate, 'double', 'IMU sample rate (the control rate)',
                      low=1.0, high=100000.0, unit='Hz'),
            ParamSpec('window_s', dp.DEFAULT_WINDOW_S, 'double', 'zero-phase window',
                      low=0.1, high=3600.0, unit='s'),
            ParamSpec('hop_s', dp.DEFAULT_HOP_S, 'double', 'new samples per window',
                      low=0.001, high=3600.0, unit='s'),
            ParamSpec('lowpass_hz', dp.DEFAULT_LOWPASS_HZ, 'double', 'low-pass cut-off',
                      low=0.0, unit='Hz'),
            ParamSpec('highpass_hz', dp.DEFAULT_HIGHPASS_HZ, 'double', 'high-pass cut-off',
                      low=0.0, unit='Hz'),
            ParamSpec('order', dp.DEFAULT_ORDER, 'int', 'Butterworth order of each filter',
                      low=1, high=dp.MAX_ORDER),
            ParamSpec('duration', 0.0, 'double',
                      "run length (s) whose last sample ends the record; 0: the scenario's",
                      low=0.0, high=86400.0, unit='s'),
        ]))
        self.names = list(p['names'])
        where = f'node {self.get_fully_qualified_name()}'
        if len(self.names) != len(mounts) or len(set(self.names)) != len(self.names) \
                or not all(n.strip() for n in self.names):
            raise InputError(where, 'parameter names', self.names,
                             f'must be {len(mounts)} distinct non-empty names, one per mount')
        fs = p['sample_rate']
        # The core checks cut-offs against Nyquist, hop against window (InputError: exit 2),
        # reported as this node's parameters.
        try:
            self.streams = {m: StampedDisplacement(
                fs, window_s=p['window_s'], hop_s=p['hop_s'], lowpass_hz=p['lowpass_hz'],
                highpass_hz=p['highpass_hz'], order=p['order']) for m in mounts}
        except InputError as error:
            raise InputError(where, f'parameter {error.field}', error.value,
                             f'{error.allowed} (with sample_rate {fs:g} Hz, window_s '
                             f'{p["window_s"]:g} s, hop_s {p["hop_s"]:g} s)') from None
        first = self.streams[mounts[0]]
        self.latency_s = first.latency_s
        duration = p['duration'] or scenario.duration
        period_ns = first.period_ns
        # The plant publishes sensors at period starts 0 .. n - 1: the last one ends the record.
        self.end_ns = (int(np.ceil(duration * fs - 1e-9)) - 1) * period_ns
        self.finished_mounts = set()

        self.diagnostics = Diagnostics(self, counters=COUNTERS, warn_counters=WARN_COUNTERS)
        for key, value in (('mounts', ','.join(mounts)), ('names', ','.join(self.names)),
                           ('latency_s', f'{self.latency_s:g}'),
                           ('min_latency_s', f'{first.stream.trailing_margin / fs:g}'),
                           ('window_s', f'{p["window_s"]:g}'), ('hop_s', f'{p["hop_s"]:g}')):
            self.diagnostics.set_value(key, value)
        self._publisher = self.create_publisher(
            JointState, topics.DISPLACEMENT, topics.DISPLACEMENT_QOS)
        # Volatile: a reader matched after a burst never gets it (the driven plant's test
        # waits on this before it feeds the node).
        self.diagnostics.set_probe('subscribers', self._publisher.get_subscription_count)
        for mount, name in zip(mounts, self.names):
            self.create_subscription(
                Imu, topics.imu_measured(mount),
                lambda msg, mount=mount, name=name: self._on_imu(mount, name, msg),
                topics.DISPLACEMENT_QOS)   # deep: a sample lost in a burst would be a gap
        self.get_logger().info(
            f'{", ".join(mounts)} at {fs:g} Hz -> {self._publisher.topic_name} as '
            f'{self.names}; latency {first.stream.trailing_margin / fs:g}-{self.latency_s:g} s, '
            f'record ends at {self.end_ns * 1e-9:g} s')

    def _on_imu(self, mount, name, msg):
        self.diagnostics.increment('received')
        if mount in self.finished_mounts:
            self.diagnostics.increment('rejected')
            self.diagnostics.increment('out_of_order')
            return
        stream = self.streams[mount]
        stamp = topics.stamp_ns(msg.header.stamp)
        before = dict(stream.counts)
        verdict, out = stream.push(stamp, msg.linear_acceleration.z)
        if verdict in REFUSALS:
            self.diagnostics.increment('rejected')
            self.diagnostics.increment(verdict)
            self.get_logger().warning(
                f'{mount}: sample at {stamp * 1e-9:.6f} s refused ({verdict})',
                throttle_duration_sec=5.0)
            return
        if verdict == 'gap':
            self.diagnostics.increment('gaps')
        self._publish(name, out)
        if stamp >= self.end_ns:
            self.finished_mounts.add(mount)
            self._publish(name, stream.flush())
            self.get_logger().info(f'{mount}: record ended at {stamp * 1e-9:g} s, flushed')
        for key in ('dropped', 'segments'):
            grown = stream.counts[key] - before[key]
            if grown:
                self.diagnostics.increment(key, grown)

    def _publish(self, name, out):
        for stamp, x, v in zip(out.stamps_ns, out.displacement, out.velocity):
            self._publisher.publish(topics.joint_state(
                _stamp(int(stamp)), [name], position=[x], velocity=[v]))
        self.diagnostics.increment('published', len(out.stamps_ns))


def _stamp(ns):
    # Integer ns straight back to a Time: the stamp of the input sample, not a rounded float.
    return Time(sec=ns // topics.NS_PER_S, nanosec=ns % topics.NS_PER_S)


def main(args=None):
    run_node(DisplacementEstimator, args)


if __name__ == '__main__':
    main()
