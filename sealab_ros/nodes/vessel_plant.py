"""vessel_plant: integrates a vessel file at its internal step and publishes the truth.

    ros2 run sealab_ros vessel_plant --ros-args -p scenario:=default -p time_mode:=lockstep

Inputs: the sea at the probes (``waves/block``, one control period of samples per message) and
the damper commands (``damper/command``). Outputs every control period: ``clock`` (in modes
sim/lockstep the plant is the clock), the specific force and angular rate at every sensor mount
(``plant/imu_truth/<mount>``) and the stroke potentiometers (``sensors/stroke``); at the output
rate the truth of every body, the suspensions and the water contacts (see topics.py).

Time modes:
- ``lockstep``: period p is integrated only after the damper command stamped t_p has arrived
  (bounded wait ``command_timeout``, counted as a timeout when it expires, then the previous
  command holds). A run is then deterministic for a seed and as fast as the graph allows,
  once t = 0 waits for the whole loop: the IMU nodes (``loop_imus``), the controller, and the
  ``loop_readers`` (``node:topic``; the graph lists its estimator's and controller's inputs).
  A loop started before its estimator subscribed had the controller answer the first stamps
  with its stale fallback and the estimator start late, by start-up timing.
- ``sim``: simulated time paced at ``real_time_factor`` against the wall clock; the latest
  command holds, for at most ``command_stale_timeout`` wall seconds: then (a controller that
  died) the vessel's nominal passive damping applies until commands come back (counted
  'stale_commands', Diagnostics WARN at once).
- ``real``: as sim at factor 1, with missed periods counted as overruns. Like lockstep it
  starts t = 0 only when the control loop is there (bounded by ``subscriber_timeout``): a
  plant that ran ahead of the estimator's and controller's start-up counted every early
  period as a missed command and, on a loaded machine, never caught up.
The plant ends the run (exit 0) after ``duration``; a diverging state ends it with exit 3.

Refused and counted: a wave block whose times are not one control period of the run's grid
('rejected'); a damper command with NaN or names not the vessel's ('rejected') or stamped more
than 1 s after the period being run ('future'). A command beyond [c_min, c_max] is applied
clipped and counted ('clipped_commands'); in sim/real one overtaken by a later stamp does not
replace it ('out_of_order').

The dampers reach a command through their first-order lag (each suspension's
``damper_bandwidth_hz`` in the vessel file, ``core.damper_laws.DamperActuator``), as the core's
closed loop does: the coefficient of period p is the lag's mean over that period under the
command it answers (or the one that holds), ``DamperActuator.hold``; the lag's state after
the period carries on to the next.

Driven dofs (a vessel variant with ``drive_bodies``, e.g. ``rescue_catamaran:driven_pontoons``)
take their motion from ``plant/drive`` (JointState: name = dof such as ``pontoon_left.heave``,
position m, velocity m/s, stamped at control-period starts): period p uses the samples at its
two ends, held linearly (``core.measured_in.drive_block``). In lockstep the plant waits for
them (``drive_timeout``); once that wait expires the feed counts as ended and the last
displacement is held (velocity 0) without waiting again. In sim/real a missing sample is held.
"""
import os
import threading
import time

import numpy as np
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from sealab_ros.core.damper_laws import DamperActuator
from sealab_ros.core.errors import InputError
from sealab_ros.core.integrators import Integrator, step_size_warnings
from sealab_ros.core.measured_in import drive_block
from sealab_ros.core.scenario import TIME_MODES
from sealab_ros.core.simulate import mount_reading, snapshot
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import node_scenario, SealabNode, StallWatcher
from sealab_ros.nodes.common import (CLOCK_QOS, Diagnostics, ParamSpec, RELIABLE_QOS,
                                     declare_validated_parameters, run_node, wake_executor,
                                     WARN_COUNTERS)

EXIT_DIVERGED = 3
DIVERGENCE_LIMIT = 1e3        # |state| beyond this (m, rad, m/s) is a diverged simulation
# Transient local like the wave_generator's writer: blocks it sent before this subscription
# matched (to a faster recorder, say) still arrive as history.
WAVE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=500, durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATENCY_KEEP = 100000         # sensor-to-command latencies kept for the percentiles

PARAMS = [
    ParamSpec('scenario', None, 'string', 'scenario name in config/scenarios or a YAML path'),
    ParamSpec('time_mode', '', 'string', 'lockstep, sim or real (empty: the scenario\'s)',
              choices=('',) + TIME_MODES),
    ParamSpec('real_time_factor', 1.0, 'double', 'simulated s per wall s in sim mode',
              low=0.01, high=1000.0),
    ParamSpec('command_timeout', 2.0, 'double', 'lockstep wait for a command (wall s)',
              low=0.001, high=600.0, unit='s'),
    # 50 control periods at 200 Hz: long enough to be a dead controller, short enough that
    # /diagnostics reports it within a second.
    ParamSpec('command_stale_timeout', 0.25, 'double',
              'sim/real: wall time without a command after which passive damping applies',
              low=0.001, high=600.0, unit='s'),
    ParamSpec('wave_timeout', 5.0, 'double', 'wait for a wave block (wall s)',
              low=0.001, high=600.0, unit='s'),
    ParamSpec('duration', 0.0, 'double', 'run length (s); 0: the scenario\'s', low=0.0,
              high=86400.0, unit='s'),
    ParamSpec('start_delay', 0.0, 'double', 'wall seconds to wait for the graph before t = 0',
              low=0.0, high=60.0, unit='s'),
    ParamSpec('wait_for_subscribers', False, 'bool',
              'before t = 0, wait until every output has a subscriber (a recorder)'),
    ParamSpec('subscriber_timeout', 30.0, 'double', 'bound of that wait (wall s)', low=0.0,
              high=600.0, unit='s'),
    ParamSpec('recorder_node', '', 'string',
              'with wait_for_subscribers: the node whose subscriptions must cover the outputs '
              'and recorded_topics before t = 0 (empty: any subscriber will do)'),
    ParamSpec('recorded_topics', [''], 'string_array',
              'topics of the other nodes that recorder_node must have subscribed to'),
    ParamSpec('loop_imus', ['scenario'], 'string_array',
              "lockstep/real: the IMU mounts whose truth must have a reader before t = 0; "
              "['scenario']: the scenario's imus (every mount if it lists none), ['']: none"),
    ParamSpec('loop_readers', [''], 'string_array',
              "lockstep/real: 'node:topic' pairs, each node (in this namespace) subscribed to "
              "its topic before t = 0: the graph's estimator and controller, so that the "
              "loop's first stamps reach them; ['']: none"),
    ParamSpec('drive_timeout', 30.0, 'double',
              'lockstep wait for a plant/drive sample of a driven dof (wall s)', low=0.001,
              high=600.0, unit='s'),
]
# After the outputs are matched, the recorder's other subscriptions (waves, estimates) come
# from the same discovery pass: give it this much more wall time.
RECORDER_SETTLE = 1.5
# After the loop readers are seen here, the other nodes' publishers (the IMUs feeding the
# estimator) match them from the same discovery pass: give them this much more wall time.
LOOP_SETTLE = 0.5
# A wave block's times must be its period's internal steps to this (s).
BLOCK_TIME_TOLERANCE = 1e-6
# A damper command stamped further ahead of the period being run is refused (as the
# damper_controller refuses its inputs).
FUTURE_COMMAND_NS = 1_000_000_000
# A command beyond [c_min, c_max] by more than this fraction of c_max is counted as clipped.
CLIP_TOLERANCE = 1e-9


class VesselPlant(SealabNode):

    def __init__(self):
        super().__init__('vessel_plant')
        p = declare_validated_parameters(self, PARAMS)
        self.scenario = node_scenario(self, p['scenario'])
        self.model = self.scenario.model()
        self.mode = p['time_mode'] or self.scenario.time_mode
        self.rtf = p['real_time_factor'] if self.mode == 'sim' else 1.0
        self.command_timeout = p['command_timeout']
        self.command_stale_timeout = p['command_stale_timeout']
        self.wave_timeout = p['wave_timeout']
        self.start_delay = p['start_delay']
        self.wait_for_subscribers = p['wait_for_subscribers']
        self.recorder_node = p['recorder_node']
        self.recorded_topics = list(p['recorded_topics'])
        # Checked before any publisher exists: a refused plant must not count as a second
        # graph's clock to a plant starting next to it.
        self.loop_readers = self._loop_readers(p['loop_readers'])
        # Readers each output named there must have matched: one per entry, and the recorder.
        recorder = 1 if self.wait_for_subscribers and self.recorder_node else 0
        self._expected_readers = {}
        for _, topic in self.loop_readers:
            self._expected_readers[topic] = self._expected_readers.get(topic, recorder) + 1
        self.subscriber_timeout = p['subscriber_timeout']
        duration = p['duration'] or self.scenario.duration
        sc = self.scenario
        self.dt = sc.internal_dt
        self.m = sc.control_every
        self.period = self.m * self.dt
        self.period_ns = int(round(self.period * 1e9))
        self.n_periods = int(np.ceil(duration / self.period - 1e-9))
        self.publish_every = sc.output_every_periods
        self.integrator = Integrator(self.model, self.dt)
        for warning in step_size_warnings(self.model, self.dt):
            self.get_logger().warning(warning)
        self.x = np.zeros(2 * self.model.n)
        # The damper set-point (the last command, or passive) and the coefficient in force.
        self.commanded = self.model.sus_c.copy()
        self.actuator = DamperActuator(bandwidth_hz=self.model.sus_bandwidth_hz,
                                       c_min=self.model.sus_c_min, c_max=self.model.sus_c_max,
                                       c0=self.model.sus_c.copy())
        self.damping = self.model.sus_c.copy()
        self.rng = np.random.default_rng(sc.seed + 7_000_003)
        self.finished = Future()

        self.diag = Diagnostics(self, counters=(
            'periods', 'commands', 'rejected', 'timeouts', 'wave_timeouts', 'end_stop_hits',
            'overruns', 'missed_commands', 'received', 'stale_commands', 'future',
            'out_of_order', 'clipped_commands'), expected_rate=None,
            warn_counters=WARN_COUNTERS + ('stale_commands', 'future', 'clipped_commands'))
        self.diag.set_value('time_mode', self.mode)
        self._cond = threading.Condition()
        self._blocks = {}
        self._commands = {}
        self._latest_command = None
        self._latest_stamp_ns = -1
        self._period_stamp_ns = 0     # the stamp of the period being run
        self._command_wall = None  # when the latest command arrived (monotonic)
        self._commands_stale = False
        self._sent_wall = {}
        self.latencies = []
        self.create_subscription(Float64MultiArray, topics.WAVE_BLOCK, self._on_block, WAVE_QOS)
        # Driven dofs: their motion comes in on plant/drive (see the module docstring).
        self.drive_timeout = p['drive_timeout']
        self.drive_names = [label.split(':', 1)[1]
                            for label in self.model.input_labels[self.model.n_probes:]]
        self._drive = {}              # period index -> (2, k) displacement, velocity; NaN: unset
        self._drive_held = np.zeros((2, len(self.drive_names)))
        self._drive_ended = False
        if self.drive_names:
            drive_sub = self.create_subscription(JointState, topics.PLANT_DRIVE, self._on_drive,
                                                 topics.DISPLACEMENT_QOS)
            self.diag.set_probe('drive_publishers', drive_sub.get_publisher_count)
        self._command_sub = self.create_subscription(JointState, topics.DAMPER_COMMAND,
                                                     self._on_command, RELIABLE_QOS)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, CLOCK_QOS)
        bodies = [b.name for b in self.model.spec.bodies]
        self.pub_odom = {b: self.create_publisher(Odometry, topics.body_odom(b), RELIABLE_QOS)
                         for b in bodies}
        self.pub_accel = {b: self.create_publisher(AccelStamped, topics.body_accel(b),
                                                   RELIABLE_QOS) for b in bodies}
        self.kin = {b.name: self.model.point_kinematics(b.name, b.cg)
                    for b in self.model.spec.bodies}
        self.pub_suspension = self.create_publisher(JointState, topics.SUSPENSION, RELIABLE_QOS)
        self.pub_contacts = self.create_publisher(JointState, topics.CONTACTS, RELIABLE_QOS)
        self.pub_stroke = self.create_publisher(JointState, topics.STROKE_SENSORS, RELIABLE_QOS)
        self.pub_imu = {m: self.create_publisher(Imu, topics.imu_truth(m), RELIABLE_QOS)
                        for m in self.model.mount_names}
        self.loop_imus = self._loop_imus(p['loop_imus'])
        self.get_logger().info(
            f'{self.model.name}: {self.n_periods} periods of {self.period * 1e3:g} ms, '
            f'{self.m} internal steps each, mode {self.mode}')
        self._thread = threading.Thread(target=self._run, name='plant-loop', daemon=True)
        self._stop = threading.Event()
        self._stall = None          # StallWatcher of the sim and real-time loop
        self._thread.start()

    # ------------------------------------------------------------------ callbacks
    def _on_block(self, msg):
        try:
            t, eta, rate = topics.parse_wave_block(msg, self.model.n_probes)
        except ValueError as error:
            self.diag.increment('rejected')
            self.get_logger().warn(f'wave block rejected: {error}', throttle_duration_sec=5.0)
            return
        index = int(round(t[0] / self.period))
        if index >= self.n_periods:
            return   # beyond this run's end: the generator's sea runs on (duration:=)
        expected = (index * self.m + np.arange(self.m + 1)) * self.dt
        if len(t) != self.m + 1 or np.max(np.abs(t - expected)) > BLOCK_TIME_TOLERANCE:
            # Stored by index, a block off the grid would drive period `index` with a sea
            # sampled at other times.
            self.diag.increment('rejected')
            self.get_logger().warn(
                f'wave block rejected: {len(t)} samples at {t[0]:.6f} .. {t[-1]:.6f} s are not '
                f'one control period of this run ({self.m + 1} samples {self.dt * 1e3:g} ms '
                f'apart starting on a multiple of {self.period * 1e3:g} ms)',
                throttle_duration_sec=5.0)
            return
        with self._cond:
            self._blocks[index] = (eta, rate)
            self._cond.notify_all()

    def _on_command(self, msg):
        names = list(msg.name)
        values = np.asarray(msg.effort, float)
        if names != self.model.suspension_names or values.shape != (self.model.n_suspensions,) \
                or not np.all(np.isfinite(values)):
            self.diag.increment('rejected')
            self.get_logger().warn(
                f'damper command rejected: names {names} effort {list(msg.effort)}; expected '
                f'{self.model.suspension_names} with finite values', throttle_duration_sec=5.0)
            return
        stamp = topics.stamp_ns(msg.header.stamp)
        if stamp > self._period_stamp_ns + FUTURE_COMMAND_NS:
            # Kept, it would wait for a period that may never come (lockstep) or be applied
            # now as the newest command (sim, real).
            self.diag.increment('future')
            self.get_logger().warn(
                f'damper command stamped {stamp * 1e-9:.3f} s refused: more than '
                f'{FUTURE_COMMAND_NS * 1e-9:g} s after the period now run '
                f'({self._period_stamp_ns * 1e-9:.3f} s)', throttle_duration_sec=5.0)
            return
        c = np.clip(values, self.model.sus_c_min, self.model.sus_c_max)
        if np.any(np.abs(c - values) > CLIP_TOLERANCE * self.model.sus_c_max):
            # A law never commands outside [c_min, c_max]: applied clipped, as a damper would
            # do, and counted, since a controller that asks for it is broken.
            self.diag.increment('clipped_commands')
            self.get_logger().warn(
                f'damper command {list(values)} N s/m clipped to {list(c)}: the dampers give '
                f'{list(self.model.sus_c_min)} .. {list(self.model.sus_c_max)} N s/m',
                throttle_duration_sec=5.0)
        now = time.monotonic()
        with self._cond:
            self._commands[stamp] = c
            if stamp >= self._latest_stamp_ns:
                # sim, real: the newest command by stamp; one overtaken in transport is not.
                self._latest_command = c
                self._latest_stamp_ns = stamp
            else:
                self.diag.increment('out_of_order')
            self._command_wall = now
            sent = self._sent_wall.pop(stamp, None)
            if sent is not None and len(self.latencies) < LATENCY_KEEP:
                self.latencies.append(now - sent)
            self._cond.notify_all()
        self.diag.increment('commands')

    def _on_drive(self, msg):
        names = list(msg.name)
        pos = np.asarray(msg.position, float)
        vel = np.asarray(msg.velocity, float)
        stamp = topics.stamp_ns(msg.header.stamp)
        index = topics.grid_index(stamp, self.period_ns)   # None: off the grid
        cols = [self.drive_names.index(n) for n in names if n in self.drive_names]
        if (not names or len(cols) != len(names) or len(set(cols)) != len(cols)
                or pos.shape != (len(names),) or vel.shape != pos.shape
                or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)))
                or index is None):
            self.diag.increment('rejected')
            self.get_logger().warn(
                f'drive sample rejected: stamp {stamp} ns, names {names}, position '
                f'{list(msg.position)}, velocity {list(msg.velocity)}; expected names among '
                f'{self.drive_names} with finite position and velocity each, stamped at a '
                f'multiple of {self.period_ns} ns', throttle_duration_sec=5.0)
            return
        with self._cond:
            entry = self._drive.setdefault(index, np.full((2, len(self.drive_names)), np.nan))
            entry[0, cols] = pos
            entry[1, cols] = vel
            self._cond.notify_all()
        self.diag.increment('drive_samples')

    def _drive_sample(self, index):
        entry = self._drive.get(index)
        return None if entry is None or np.isnan(entry).any() else entry

    def _apply_drive(self, p, u, ud):
        """Fill the driven-dof columns of period p's input rows from plant/drive."""
        ends = []
        for index in (p, p + 1):
            wait = self.drive_timeout if self.mode == 'lockstep' and not self._drive_ended \
                else 0.0
            if self._wait(lambda: self._drive_sample(index) is not None, wait):
                with self._cond:
                    sample = self._drive_sample(index).copy()
                self._drive_held = np.vstack([sample[0], np.zeros_like(sample[0])])
            else:
                self.diag.increment('drive_timeouts')
                self._drive_ended = self.mode == 'lockstep'
                sample = self._drive_held
            ends.append(sample)
        with self._cond:
            for old in [k for k in self._drive if k < p]:
                del self._drive[old]
        n_p = self.model.n_probes
        u[:, n_p:], ud[:, n_p:] = drive_block(ends[0][0], ends[0][1], ends[1][0], ends[1][1],
                                              self.m)

    # ------------------------------------------------------------------ loop
    def _wait(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        with self._cond:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._stop.is_set():
                    return False
                self._cond.wait(min(remaining, 0.1))
        return True

    def _run(self):
        code = 0
        try:
            code = self._loop()
        except Exception as error:  # noqa: BLE001 - report and end the run, never hang
            if self._stop.is_set() or not self.context.ok():
                return  # a stop signal shut rclpy down under a publish: a clean stop
            self.get_logger().error(f'plant loop failed: {error!r}')
            code = 1
        finally:
            if self._stall is not None:
                self._stall.close()
        if not self.finished.done():
            self.finished.set_result(code)
        wake_executor(self)

    def _outputs(self):
        pubs = [self.pub_clock, self.pub_suspension, self.pub_stroke, *self.pub_odom.values(),
                *self.pub_accel.values(), *self.pub_imu.values()]
        if self.model.contact_names:
            pubs.append(self.pub_contacts)
        return pubs

    def _wait_for_recorder(self, deadline):
        """Until recorder_node subscribes to every output and recorded topic (bounded)."""
        if not self.recorder_node:
            return
        wanted = [p.topic_name for p in self._outputs()] + [
            self.resolve_topic_name(t) for t in self.recorded_topics if t]

        # This graph's recorder: a second graph's recorder may record our topics too.
        missing = self._poll(lambda: [t for t in wanted
                                      if not self._subscribed(self.recorder_node, t)], deadline)
        if missing and not self._stop.is_set():
            self.get_logger().warn(
                f'starting before {self.recorder_node} subscribed to {missing}: their '
                'first messages may be missing from the bag')

    def _poll(self, pending, deadline):
        """Call ``pending`` every 50 ms until it returns something falsy, the wall-clock
        ``deadline`` (monotonic) passes or the node stops; return its last value."""
        left = pending()
        while left and time.monotonic() < deadline and not self._stop.is_set():
            time.sleep(0.05)
            left = pending()
        return left

    def _subscribed(self, node, topic):
        """Whether ``node`` of this plant's namespace has subscribed to ``topic``, as the
        graph shows it here."""
        namespace = self.get_namespace()
        return any(info.node_name == node and info.node_namespace == namespace
                   for info in self.get_subscriptions_info_by_topic(topic))

    def _shared_topics(self):
        """Why this graph cannot start, if another graph runs in its namespace on the same ROS
        domain (two clocks, two seas, two controllers on one set of topics), else ''."""
        own = {self.pub_clock.topic_name: 'vessel_plant',
               self.resolve_topic_name(topics.WAVE_BLOCK): 'wave_generator',
               self.resolve_topic_name(topics.DAMPER_COMMAND): 'damper_controller'}
        shared = {topic: count for topic in own
                  if (count := self.count_publishers(topic)) > 1}
        if not shared:
            return ''
        listed = ', '.join(f'{topic} ({count} {own[topic]} publishers)'
                           for topic, count in shared.items())
        return (f'another graph runs in namespace {self.get_namespace()} on ROS_DOMAIN_ID '
                f'{os.environ.get("ROS_DOMAIN_ID", "0")}: {listed}; not starting, as both '
                'runs would mix their messages. Give this run its own --namespace (or '
                'ROS_DOMAIN_ID)')

    def _loop_imus(self, names):
        """The mounts of the loop_imus parameter, checked against the vessel's."""
        if list(names) == ['scenario']:
            return list(self.scenario.imus or self.model.mount_names)
        names = [n for n in names if n]
        unknown = [n for n in names if n not in self.pub_imu]
        if unknown:
            raise InputError(f'node {self.get_fully_qualified_name()}', 'parameter loop_imus',
                             unknown,
                             f'must be sensor mounts of {self.model.name}: '
                             f"{list(self.model.mount_names)}, ['scenario'] or ['']")
        return names

    def _loop_readers(self, entries):
        """The (node, resolved topic) pairs of the loop_readers parameter."""
        pairs = []
        for entry in (e for e in entries if e):
            node, sep, topic = entry.partition(':')
            if not sep or not node or not topic or ':' in topic:
                raise InputError(f'node {self.get_fully_qualified_name()}',
                                 'parameter loop_readers', entry,
                                 "entries 'node:topic' (a node name of this namespace and a "
                                 "topic it subscribes to, e.g. 'state_estimator:sensors/stroke')"
                                 ", or [''] for none")
            pairs.append((node, self.resolve_topic_name(topic)))
        return pairs

    def _unmatched_readers(self):
        """The loop_readers pairs whose node has not subscribed to its topic yet."""
        return [f'{node}:{topic}' for node, topic in self.loop_readers
                if not self._subscribed(node, topic)]

    def _short_readers(self):
        """This plant's outputs whose writer has matched fewer readers than expected: one per
        loop_readers entry on the topic, and the recorder's. Seen from the graph a reader may
        be there before this writer has matched it: CI read /plant/imu_truth/hull_imu matched
        by the recorder alone at t = 0, the IMU node missed the first sample, and the loop
        waited for the controller's fallback."""
        return [f'{p.topic_name} ({p.get_subscription_count()} of {count})'
                for p in self._outputs()
                if p.get_subscription_count() < (count := self._expected_readers.get(
                    p.topic_name, 0))]

    def _loop_matched(self):
        """Lockstep/real: the graph's IMUs read the sensors and a controller is there to
        answer (a graph without IMU nodes passes loop_imus [''], or this waits its timeout)."""
        return (all(self.pub_imu[m].get_subscription_count() > 0 for m in self.loop_imus)
                and self.count_publishers(self.resolve_topic_name(topics.DAMPER_COMMAND)) > 0
                and self._command_sub.get_publisher_count() > 0)

    def _loop(self):
        if self.start_delay:
            time.sleep(self.start_delay)
        if self.mode in ('lockstep', 'real'):
            deadline = time.monotonic() + self.subscriber_timeout
            if self._poll(lambda: not self._loop_matched(), deadline):
                missing = [self.pub_imu[m].topic_name for m in self.loop_imus
                           if self.pub_imu[m].get_subscription_count() == 0]
                if self._command_sub.get_publisher_count() == 0:
                    missing.append(self._command_sub.topic_name + ' (a publisher)')
                self.get_logger().warn(
                    f'starting without the loop after {self.subscriber_timeout:g} s: nothing '
                    f'on {missing}')
            # A controller answers a stamp its estimator never saw with its stale fallback
            # (0.5 s wall later), and the estimator then starts stamps late: a lockstep run of
            # sealab_sea_hook read 0.571 g where one with the estimator up in time reads 0.646.
            unmatched = self._poll(self._unmatched_readers, deadline)
            if unmatched:
                self.get_logger().warn(
                    f'starting before {unmatched} subscribed: the loop\'s first stamps may '
                    'miss them (the controller then answers with its stale fallback)')
        if self.wait_for_subscribers:
            deadline = time.monotonic() + self.subscriber_timeout
            missing = self._poll(lambda: [p.topic_name for p in self._outputs()
                                          if p.get_subscription_count() == 0], deadline)
            if missing:
                self.get_logger().warn(f'starting without subscribers on {missing}')
            else:
                self._wait_for_recorder(deadline)
                time.sleep(RECORDER_SETTLE)
        if self.mode in ('lockstep', 'real') and self.loop_readers:
            short = self._poll(self._short_readers, time.monotonic() + self.subscriber_timeout)
            if short:
                self.get_logger().warn(f'starting with outputs short of their readers: {short}')
            time.sleep(LOOP_SETTLE)
        shared = self._shared_topics()
        if shared:
            self.get_logger().error(shared)
            return 2
        n_p = self.model.n_probes
        u = np.zeros((self.m + 1, self.model.n_inputs))
        ud = np.zeros_like(u)
        last_eta = np.zeros(n_p)
        if self.mode in ('sim', 'real'):
            # Nothing here waits on a peer for long (a wave block comes ahead of time): a
            # period that does not end within STALL_REPORT_AFTER prints the plant's stacks.
            self._stall = StallWatcher(self.get_name())
        wall0 = time.monotonic()
        for p in range(self.n_periods):
            if self._stall is not None:
                self._stall.beat()
            if self._stop.is_set():
                return 0
            t_p = p * self.period
            stamp = topics.to_stamp(t_p)
            stamp_ns = p * self.period_ns
            self._period_stamp_ns = stamp_ns
            if not self._wait(lambda: p in self._blocks, self.wave_timeout):
                self.diag.increment('wave_timeouts')
                eta = np.tile(last_eta, (self.m + 1, 1))
                rate = np.zeros_like(eta)
            else:
                with self._cond:
                    eta, rate = self._blocks.pop(p)
                    for old in [k for k in self._blocks if k < p]:
                        del self._blocks[old]
            u[:, :n_p] = eta
            ud[:, :n_p] = rate
            if self.drive_names:
                self._apply_drive(p, u, ud)
            last_eta = eta[-1]
            snap = snapshot(self.model, self.integrator, self.x, u[0], ud[0], self.damping)
            clock = Clock()
            clock.clock = stamp
            self.pub_clock.publish(clock)
            with self._cond:
                self._sent_wall[stamp_ns] = time.monotonic()
            self._publish_sensors(stamp, snap)
            if p % self.publish_every == 0:
                self._publish_truth(stamp, snap, u[0])
            if self.mode == 'lockstep':
                if self._wait(lambda: stamp_ns in self._commands, self.command_timeout):
                    with self._cond:
                        self.commanded = self._commands.pop(stamp_ns)
                else:
                    self.diag.increment('timeouts')
                with self._cond:
                    for old in [k for k in self._commands if k < stamp_ns]:
                        del self._commands[old]
            else:
                with self._cond:
                    # The previous period's command never came back in time: a missed period.
                    if self._sent_wall.pop(stamp_ns - self.period_ns, None) is not None:
                        self.diag.increment('missed_commands')
                    if self._latest_command is not None:
                        self.commanded = self._latest_command
                    self._commands.clear()
                    command_wall = self._command_wall
                self._check_command_stale(wall0 if command_wall is None else command_wall)
            self.damping = self.actuator.hold(self.commanded, self.period)
            states = self.integrator.step_block(self.x, u, ud, self.damping)
            self.x = states[-1]
            if not np.all(np.isfinite(self.x)) or np.abs(self.x).max() > DIVERGENCE_LIMIT:
                labels = self.model.dof_labels
                state = {lab: float(v) for lab, v in zip(labels, self.x[:self.model.n])}
                self.diag.fault(f'simulation diverged at t = {t_p + self.period:.3f} s: {state}')
                self.get_logger().error(
                    f'simulation diverged at t = {t_p + self.period:.3f} s, state {state}; '
                    f'stopping the run (check stiffness, end stops and internal_dt)')
                self.diag.wait_for_delivery()  # the recorder must get the report with the state
                return EXIT_DIVERGED
            self.diag.increment('periods')
            if self.mode in ('sim', 'real'):
                target = wall0 + (p + 1) * self.period / self.rtf
                delay = target - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif self.mode == 'real' and delay < -self.period:
                    self.diag.increment('overruns')
        final = Clock()
        final.clock = topics.to_stamp(self.n_periods * self.period)
        self.pub_clock.publish(final)
        self._report(time.monotonic() - wall0)
        if self._stall is not None:     # the loop is over: the delivery wait is no stall
            self._stall.close()
            self._stall = None
        self._wait_for_delivery()
        return 0

    def _wait_for_delivery(self, timeout=2.0):
        """Bounded wait until a lagging recorder has every truth message: an exit with
        messages still in flight would lose them."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout
        for pub in self._outputs():
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                break

    def _check_command_stale(self, since):
        """sim/real: no command for command_stale_timeout: passive damping, reported."""
        quiet = time.monotonic() - since
        if quiet <= self.command_stale_timeout:
            if self._commands_stale:
                self._commands_stale = False
                self.diag.set_value('commands', 'ok')
                self.get_logger().info('damper commands are back')
            return
        self.commanded = self.model.sus_c.copy()
        if not self._commands_stale:
            self._commands_stale = True
            self.diag.set_value('commands', f'stale for {quiet:.2f} s: passive damping')
            self.get_logger().warning(
                f'no damper command for {quiet:.2f} s: applying the passive damping '
                f'{self.model.sus_c.tolist()} N s/m until commands come back')
        self.diag.increment('stale_commands')

    def _report(self, wall):
        simulated = self.n_periods * self.period
        self.get_logger().info(
            f'simulated {simulated:.3f} s in {wall:.3f} s wall: real-time factor '
            f'{simulated / max(wall, 1e-9):.2f}')
        if self.latencies:
            lat = np.array(self.latencies) * 1e3
            self.get_logger().info(
                f'sensor-to-command latency over {len(lat)} periods: p50 '
                f'{np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, max '
                f'{lat.max():.2f} ms')
        counts = {k: self.diag.count(k) for k in (
            'periods', 'commands', 'rejected', 'timeouts', 'wave_timeouts', 'overruns',
            'missed_commands', 'stale_commands', 'future', 'out_of_order', 'clipped_commands')}
        self.get_logger().info(f'run finished: {counts}')

    # ------------------------------------------------------------------ publishing
    def _publish_sensors(self, stamp, snap):
        for mount, pub in self.pub_imu.items():
            f, w = mount_reading(self.model, mount, snap)
            msg = Imu()
            msg.header.stamp = stamp
            msg.header.frame_id = mount
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
                float(v) for v in f)
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
                float(v) for v in w)
            msg.orientation_covariance[0] = -1.0
            pub.publish(msg)
        noise = self.scenario.stroke_noise_std
        measured = snap.stroke + (self.rng.normal(0.0, noise, snap.stroke.shape)
                                  if noise > 0 else 0.0)
        # effort: the damper coefficient in force over the period ending at this stamp (the
        # damper driver's feedback), so the estimator steps with it by stamp, not by arrival.
        self.pub_stroke.publish(topics.joint_state(stamp, self.model.suspension_names,
                                                   position=measured, effort=self.damping))

    def _publish_truth(self, stamp, snap, u0):
        m = self.model
        hits = int(np.count_nonzero(snap.end_stop_active))
        if hits:
            self.diag.increment('end_stop_hits', hits)
        for body, kin in self.kin.items():
            z = float(kin.vertical_q @ snap.q + kin.vertical_u @ u0)
            roll = float(kin.roll_q @ snap.q)
            pitch = float(kin.pitch_q @ snap.q)
            odom = Odometry()
            odom.header.stamp = stamp
            odom.header.frame_id = topics.WORLD_FRAME
            odom.child_frame_id = body
            odom.pose.pose.position.z = z
            qx, qy, qz, qw = topics.quaternion_from_roll_pitch(roll, pitch)
            o = odom.pose.pose.orientation
            o.x, o.y, o.z, o.w = qx, qy, qz, qw
            odom.twist.twist.linear.z = float(kin.vertical_q @ snap.v)
            odom.twist.twist.angular.x = float(kin.roll_q @ snap.v)
            odom.twist.twist.angular.y = float(kin.pitch_q @ snap.v)
            self.pub_odom[body].publish(odom)
            accel = AccelStamped()
            accel.header.stamp = stamp
            accel.header.frame_id = body
            accel.accel.linear.z = float(kin.vertical_q @ snap.a)
            accel.accel.angular.x = float(kin.roll_q @ snap.a)
            accel.accel.angular.y = float(kin.pitch_q @ snap.a)
            self.pub_accel[body].publish(accel)
        self.pub_suspension.publish(topics.joint_state(
            stamp, m.suspension_names, position=snap.stroke, velocity=snap.stroke_rate,
            effort=snap.suspension_force))
        if m.contact_names:
            self.pub_contacts.publish(topics.joint_state(
                stamp, m.contact_names, position=snap.contact_wet.astype(float),
                effort=snap.contact_force))

    def destroy_node(self):
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args=None):
    run_node(VesselPlant, args)


if __name__ == '__main__':
    main()
