"""imu_sensor: one sensor mount's true specific force and rate through the IMU error model.

    ros2 run sealab_ros imu_sensor --ros-args -p scenario:=default -p mount:=platform_imu

Subscribes ``plant/imu_truth/<mount>`` (sensor_msgs/Imu, no errors), feeds every sample, one
at a time, to a seeded streaming ``ImuModel`` (preset ``ideal``, ``mems_16g`` or ``tactical``,
at the scenario's control rate) and publishes ``imu/<mount>`` with the truth's stamp, frame
``<mount>``, the noise covariances of the model and no orientation (orientation_covariance[0]
= -1). The same input stream gives the same output stream: the model keeps its state and its
random streams come from ``seed``. A truth sample with NaN or inf, or beyond
``common.IMPLAUSIBLE`` (1000 g, 1000 rad/s), or stamped not after the last one
(``out_of_order``), is counted as rejected and never reaches the model (it would poison its
filters for the rest of the run, or run them backwards in time).

QoS: ``imu/<mount>`` is published reliable (depth 100), not best effort. In lockstep a lost
sample would make a run depend on the network, and a reliable publisher still serves
best-effort subscribers (a reliable subscriber cannot match a best-effort publisher).
"""

from sensor_msgs.msg import Imu

from sealab_ros.core.errors import InputError
from sealab_ros.core.imu_model import imu_covariance, ImuModel
from sealab_ros.core.scenario import IMU_PRESETS
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import node_scenario, SealabNode
from sealab_ros.nodes.common import (declare_validated_parameters, Diagnostics, ParamSpec,
                                     SCENARIO_PARAMETER)
from sealab_ros.nodes.common import IMPLAUSIBLE, RELIABLE_QOS, reject_nonfinite, run_node

#: Bounds of a truth sample: three specific forces, then three angular rates.
TRUTH_BOUND = (IMPLAUSIBLE['acceleration'],) * 3 + (IMPLAUSIBLE['angular_rate'],) * 3

NODE_NAME = 'imu_sensor'
SEED_PER_SCENARIO_SEED = 1000  # default seed: scenario.seed * 1000 + index of the mount
NO_ORIENTATION = -1.0          # sensor_msgs/Imu: orientation_covariance[0] = -1, not estimated
MEASURED_QOS = RELIABLE_QOS


def default_seed(scenario, mounts, mount):
    """Seed of a mount's error model when none is given: distinct per mount, fixed per run."""
    return scenario.seed * SEED_PER_SCENARIO_SEED + list(mounts).index(mount)


class ImuSensor(SealabNode):
    """Turn the truth at one mount into a measurement, sample by sample."""

    def __init__(self):
        super().__init__(NODE_NAME)
        p = declare_validated_parameters(self, [SCENARIO_PARAMETER], warn_unknown=False)
        scenario = node_scenario(self, p['scenario'])
        model = scenario.model()
        mounts = tuple(model.mount_names)
        if not mounts:
            raise InputError(scenario.source, 'vessel', scenario.vessel,
                             'has no sensor mounts, so there is no IMU to simulate')
        p.update(declare_validated_parameters(self, [
            ParamSpec('mount', None, 'string', 'sensor mount of the vessel', choices=mounts),
            ParamSpec('preset', scenario.imu_preset, 'string', 'IMU error model',
                      choices=IMU_PRESETS),
        ], warn_unknown=False))
        self.mount = p['mount']
        p.update(declare_validated_parameters(self, [
            ParamSpec('seed', default_seed(scenario, mounts, self.mount), 'int',
                      'seed of the error model (default: scenario seed * 1000 + mount index)',
                      low=0),
        ]))
        self.preset = p['preset']
        self.seed = p['seed']
        rate = scenario.control_rate
        self.model = ImuModel.preset(self.preset, input_rate_hz=rate, output_rate_hz=rate,
                                     seed=self.seed)
        covariance = imu_covariance(self.model)
        self._accel_covariance = list(covariance.linear_acceleration)
        self._gyro_covariance = list(covariance.angular_velocity)
        self._orientation_covariance = [NO_ORIENTATION] + [0.0] * 8

        self.diagnostics = Diagnostics(self, counters=('received', 'published', 'rejected',
                                                       'out_of_order'))
        self._last_stamp_ns = None
        for key, value in (('mount', self.mount), ('preset', self.preset),
                           ('seed', str(self.seed))):
            self.diagnostics.set_value(key, value)
        self._publisher = self.create_publisher(
            Imu, topics.imu_measured(self.mount), MEASURED_QOS)
        self.create_subscription(
            Imu, topics.imu_truth(self.mount), self._on_truth, RELIABLE_QOS)
        self.get_logger().info(
            f'{self.mount}: preset {self.preset}, seed {self.seed}, {rate:g} Hz; '
            f'{topics.imu_truth(self.mount)} -> {self._publisher.topic_name}')

    def _on_truth(self, msg):
        self.diagnostics.increment('received')
        stamp_ns = topics.stamp_ns(msg.header.stamp)
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            # The IMU's filters run sample after sample: a repeated or older stamp is refused.
            self.diagnostics.increment('rejected')
            self.diagnostics.increment('out_of_order')
            self.get_logger().warning(
                f'{self.mount}: truth sample at {stamp_ns * 1e-9:.6f} s not after the last '
                f'({self._last_stamp_ns * 1e-9:.6f} s) rejected', throttle_duration_sec=5.0)
            return
        a, w = msg.linear_acceleration, msg.angular_velocity
        values = reject_nonfinite((a.x, a.y, a.z, w.x, w.y, w.z), self.diagnostics,
                                  bound=TRUTH_BOUND)
        if values is None:
            self.get_logger().warning(
                f'{self.mount}: truth sample with NaN, inf or a value beyond '
                f'{IMPLAUSIBLE["acceleration"]:g} m/s^2 / {IMPLAUSIBLE["angular_rate"]:g} '
                'rad/s rejected', throttle_duration_sec=5.0)
            return
        self._last_stamp_ns = stamp_ns
        reading = self.model.step(values[:3], values[3:])
        if reading is None:  # only when decimating, which this node never does
            return
        _, accel, gyro = reading
        out = Imu()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.mount
        out.orientation_covariance = self._orientation_covariance
        out.linear_acceleration.x, out.linear_acceleration.y, out.linear_acceleration.z = (
            float(v) for v in accel)
        out.angular_velocity.x, out.angular_velocity.y, out.angular_velocity.z = (
            float(v) for v in gyro)
        out.linear_acceleration_covariance = self._accel_covariance
        out.angular_velocity_covariance = self._gyro_covariance
        self._publisher.publish(out)
        self.diagnostics.increment('published')


def main(args=None):
    run_node(ImuSensor, args)


if __name__ == '__main__':
    main()
