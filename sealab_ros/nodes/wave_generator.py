"""wave_generator: the scenario's sea at the hull probes, one control period per message.

    ros2 run sealab_ros wave_generator --ros-args -p scenario:=default -p time_mode:=lockstep

The whole sea record is computed once at start (``sea_record``: seeded, so the same scenario
gives bit-identical blocks). For control period p (``T = control_every * internal_dt``,
``t_p = p T``) the node publishes on ``waves/block`` the samples ``k = p m .. p m + m``
(m = control_every; m + 1 rows, the last row is the first of the next block) as rows
``[t, eta_1..eta_n, rate_1..rate_n]``, and on ``waves/probes`` (JointState, for people and bags)
every sample of that period that falls on the output rate.

Pacing: blocks are kept published up to ``lead_periods`` periods ahead, that is periods
``0 .. c + lead - 1`` where c is the current period:

- ``lockstep``/``sim``: c is the period of the latest ``clock`` message (0 before the first),
  so without a clock the node publishes the first ``lead`` periods and waits;
- ``real``: c is the wall time (steady clock) since the first subscriber matched, over T,
  but at most ``depth - lead`` before the plant's first ``clock`` message (so a plant that
  matches after a recorder still finds block 0 in the transient-local history); from the
  first clock on, the wall time since that clock's own time.

In every mode publishing starts only once ``waves/block`` has a subscriber: the block topic is
reliable but volatile, so blocks published before the plant has matched would be lost for it.
After the last period the node keeps running (the plant ends the run) and publishes no more.
"""

import math
import time

import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sealab_ros.core.errors import InputError
from sealab_ros.core.scenario import startup_ramp, sea_record, TIME_MODES
from sealab_ros.nodes import topics
from sealab_ros.nodes.common import node_scenario, SealabNode
from sealab_ros.nodes.common import (CLOCK_QOS, declare_validated_parameters, Diagnostics,
                                     SCENARIO_PARAMETER)
from sealab_ros.nodes.common import ParamSpec, run_node, SENSOR_QOS

NODE_NAME = 'wave_generator'
DEFAULT_LEAD_PERIODS = 20
MAX_LEAD_PERIODS = 1000
MIN_BLOCK_DEPTH = 200            # history of waves/block; always >= 2 x lead
PUMP_PERIOD = 0.02               # s (steady) between catch-up passes in lockstep/sim
NO_SUBSCRIBER_WARN_AFTER = 5.0   # s without a subscriber before the first warning
NO_SUBSCRIBER_WARN_EVERY = 30.0  # s between further warnings


def parameters(scenario):
    """The parameters that depend on the scenario (declared once it is loaded)."""
    return [
        ParamSpec('lead_periods', DEFAULT_LEAD_PERIODS, 'int',
                  'control periods of sea published ahead of the current period',
                  low=1, high=MAX_LEAD_PERIODS),
        ParamSpec('time_mode', scenario.time_mode, 'string',
                  "pacing: lockstep or sim (by the clock topic), real (by the wall clock); "
                  "empty: the scenario's", choices=TIME_MODES + ('',)),
    ]


def block_qos(lead):
    """Reliable, with room for two leads of unacknowledged blocks; transient local so a
    recorder that matches after the first blocks went out still gets them."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
        depth=max(MIN_BLOCK_DEPTH, 2 * lead), durability=DurabilityPolicy.TRANSIENT_LOCAL)


def earth_fixed_rate(scenario, model, t, field):
    """Earth-fixed vertical velocity of the ramped surface at the probes, (len(t), n_probes).

    For a wave field ``d(r eta)/dt = r w + r' eta`` with w the surface's own vertical velocity;
    impact inputs are prescribed earth-fixed motions, so their velocity is already that.
    """
    if not hasattr(field, 'vertical_velocity'):
        return np.asarray(field.velocity, float)
    r, r1 = startup_ramp(t, scenario.ramp_time)
    return field.vertical_velocity * r[:, None] + field.elevation * r1[:, None]


class WaveGenerator(SealabNode):
    """Publish the precomputed sea record block by block, paced by the clock or the wall."""

    def __init__(self):
        super().__init__(NODE_NAME)
        p = declare_validated_parameters(self, [SCENARIO_PARAMETER], warn_unknown=False)
        scenario = node_scenario(self, p['scenario'])
        model = scenario.model()
        p.update(declare_validated_parameters(self, parameters(scenario)))
        self.mode = p['time_mode'] or scenario.time_mode
        self.lead = p['lead_periods']

        t, u, ud, field = sea_record(scenario, model)
        n_p = model.n_probes
        self._t = t
        self._eta = u[:, :n_p]
        self._rate = ud[:, :n_p]
        self._vertical = earth_fixed_rate(scenario, model, t, field)
        for name, values in (('elevation', self._eta), ('elevation rate', self._rate),
                             ('vertical velocity', self._vertical)):
            if not np.all(np.isfinite(values)):
                raise InputError(scenario.source, 'sea', scenario.sea,
                                 f'gives a sea record with NaN or inf {name}')
        self._names = list(model.probe_names)
        self._m = scenario.control_every
        self._output_every = scenario.output_every
        self.period = self._m * scenario.internal_dt
        self.period_ns = int(round(self.period * topics.NS_PER_S))
        self.periods = scenario.control_periods
        available = (len(t) - 1) // self._m
        if available < self.periods:
            self.get_logger().warning(
                f'the sea record covers {available} of {self.periods} control periods; '
                f'publishing {available}')
            self.periods = available

        self._next = 0               # next period to publish
        self._current = 0            # current period (clock or wall)
        self._matched = False        # waves/block has had a subscriber
        self._finished_logged = False
        self._started = time.monotonic()
        self._next_warning = self._started + NO_SUBSCRIBER_WARN_AFTER
        self._wall_origin = None
        self._clock_anchored = False  # real mode: pacing follows the plant's first clock
        qos = block_qos(self.lead)
        self._burst = qos.depth // 2  # blocks per callback at most: never overrun the history

        self.diagnostics = Diagnostics(
            self, counters=('received', 'published', 'rejected'), rate_counter='published')
        self.diagnostics.set_value('time_mode', self.mode)
        self.diagnostics.set_value('periods', str(self.periods))
        self.diagnostics.set_value('lead_periods', str(self.lead))
        self._blocks = self.create_publisher(Float64MultiArray, topics.WAVE_BLOCK, qos)
        self._probes = self.create_publisher(JointState, topics.WAVE_PROBES, SENSOR_QOS)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._pre_clock_cap = qos.depth - self.lead
        if self.mode == 'real':
            self._timer = self.create_timer(self.period, self._on_wall_tick, clock=steady)
            self.create_subscription(Clock, topics.CLOCK, self._on_real_clock, CLOCK_QOS)
        else:
            self.create_subscription(Clock, topics.CLOCK, self._on_clock, CLOCK_QOS)
            self._timer = self.create_timer(PUMP_PERIOD, self._advance, clock=steady)
        self.get_logger().info(
            f'{scenario.name}: {self.periods} periods of {self.period * 1e3:g} ms '
            f'({self._m + 1} samples x {n_p} probes), mode {self.mode}, lead {self.lead}; '
            f'waiting for a subscriber on {self._blocks.topic_name}')

    # -- pacing --------------------------------------------------------------------------------

    def _on_clock(self, msg):
        self.diagnostics.increment('received')
        ns = topics.stamp_ns(msg.clock)
        if ns < 0:
            self.diagnostics.increment('rejected')
            return
        # A clock that goes back (a restarted plant, a replay) never withdraws published blocks.
        self._current = max(self._current, ns // self.period_ns)
        self._advance()

    def _on_wall_tick(self):
        if self._wall_origin is not None:
            elapsed = time.monotonic() - self._wall_origin
            current = int(math.floor(elapsed / self.period + 1e-9))
            if not self._clock_anchored:
                current = min(current, self._pre_clock_cap)
            self._current = current
        self._advance()

    def _on_real_clock(self, msg):
        # The plant publishes clock in real mode too: its first one anchors the wall pacing,
        # which would otherwise run ahead of a plant that started after the first subscriber.
        self.diagnostics.increment('received')
        if self._clock_anchored or not self._matched:
            return
        ns = topics.stamp_ns(msg.clock)
        if ns < 0:
            self.diagnostics.increment('rejected')
            return
        self._clock_anchored = True
        self._wall_origin = time.monotonic() - ns * 1e-9

    def _subscribed(self):
        if self._matched:
            return True
        now = time.monotonic()
        if self._blocks.get_subscription_count() > 0:
            self._matched = True
            self._wall_origin = now
            self.get_logger().info(
                f'{self._blocks.topic_name} has a subscriber after {now - self._started:.1f} s; '
                'publishing')
            return True
        if now >= self._next_warning:
            self._next_warning = now + NO_SUBSCRIBER_WARN_EVERY
            self.get_logger().warning(
                f'no subscriber on {self._blocks.topic_name} after {now - self._started:.0f} s; '
                'still waiting (the plant may start later)')
        return False

    def _advance(self):
        """Publish blocks up to period ``current + lead - 1`` (a bounded burst per call)."""
        if self._next >= self.periods:
            self._finish()
            return
        if not self._subscribed():
            return
        target = min(self.periods, self._current + self.lead, self._next + self._burst)
        while self._next < target:
            self._publish_period(self._next)
            self._next += 1
        self.diagnostics.set_value('next_period', str(self._next))
        if self._next >= self.periods:
            self._finish()

    def _finish(self):
        if self._finished_logged:
            return
        self._finished_logged = True
        self._timer.cancel()  # nothing left to catch up; a clock still arriving is harmless
        self.get_logger().info(
            f'published all {self.periods} periods; idle until the run ends')

    # -- publishing ----------------------------------------------------------------------------

    def _publish_period(self, p):
        first = p * self._m
        rows = slice(first, first + self._m + 1)
        self._blocks.publish(topics.wave_block_message(
            self._t[rows], self._eta[rows], self._rate[rows]))
        self.diagnostics.increment('published')
        # Probe samples of this period on the output grid; the last period also has its end.
        stop = first + self._m + (1 if p == self.periods - 1 else 0)
        start = -(-first // self._output_every) * self._output_every
        for k in range(start, stop, self._output_every):
            self._probes.publish(topics.joint_state(
                topics.to_stamp(self._t[k]), self._names, position=self._eta[k],
                velocity=self._rate[k], effort=self._vertical[k], frame=topics.WORLD_FRAME))


def main(args=None):
    run_node(WaveGenerator, args)


if __name__ == '__main__':
    main()
