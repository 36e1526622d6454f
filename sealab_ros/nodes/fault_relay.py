"""fault_relay: republish topics with seeded message loss and delay, for fault tests.

    ros2 run sealab_ros fault_relay --ros-args \\
        -p "topics:=[imu/platform_imu, sensors/stroke]" -p "types:=[Imu, JointState]" \\
        -p prefix:=faulty/ -p drop_probability:=0.1 -p jitter:=0.02 -p seed:=3

Every message on each of ``topics`` is dropped with probability ``drop_probability`` (counted
'dropped'), else published on ``prefix + topic`` after ``delay + U(0, jitter)`` seconds of
wall time. Topic i draws from its own generator seeded ``seed + i``, one drop draw and one
delay draw per message, so the same input stream gives the same pattern. ``keep_order``
(default) never releases a message before the one received before it on the same topic, as a
reliable DDS reader would see a slow link: the delays vary but the order holds; with
``keep_order:=false`` messages may overtake each other. Both sides are RELIABLE, like the
graph's sensor topics. One node relays all topics (a process per topic costs a core's share
on a small machine). To put the relay in front of a node, remap that node's subscriptions to
the prefixed topics.
"""
from collections import deque
import threading
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from sealab_ros.nodes.common import SealabNode
from sealab_ros.nodes.common import (declare_validated_parameters, Diagnostics,
                                     ParameterError, ParamSpec, RELIABLE_QOS, run_node)

NODE_NAME = 'fault_relay'
MESSAGE_TYPES = {
    'Imu': Imu,
    'JointState': JointState,
    'Odometry': Odometry,
    'AccelStamped': AccelStamped,
    'Float64MultiArray': Float64MultiArray,
}
PARAMETERS = [
    ParamSpec('topics', None, 'string_array', 'topics to relay'),
    ParamSpec('types', None, 'string_array', 'message type of each topic',
              choices=tuple(MESSAGE_TYPES)),
    ParamSpec('prefix', 'faulty/', 'string', 'output topic = prefix + input topic'),
    ParamSpec('drop_probability', 0.0, 'double', 'chance that a message is dropped',
              low=0.0, high=1.0),
    ParamSpec('delay', 0.0, 'double', 'fixed delay of every message', low=0.0, high=10.0,
              unit='s'),
    ParamSpec('jitter', 0.0, 'double', 'extra delay drawn uniformly from [0, jitter]',
              low=0.0, high=10.0, unit='s'),
    ParamSpec('seed', 0, 'int', 'seed of the drop and delay draws', low=0),
    ParamSpec('keep_order', True, 'bool', 'never release a message before an earlier one'),
]


class _Stream:
    """One relayed topic: its generator and the last release time given out."""

    def __init__(self, publisher, seed):
        self.publisher = publisher
        self.rng = np.random.default_rng(seed)
        self.last_release = 0.0


class FaultRelay(SealabNode):
    """Drop and delay the messages of some topics on their way to others."""

    def __init__(self):
        super().__init__(NODE_NAME)
        p = self.params = declare_validated_parameters(self, PARAMETERS)
        name = self.get_fully_qualified_name()
        if len(p['types']) != len(p['topics']) or not p['prefix'].strip('/'):
            raise ParameterError(name, 'types', p['types'],
                                 f'must give one type per topic ({len(p["topics"])}), with a '
                                 'non-empty prefix')
        self.drop_probability = p['drop_probability']
        self.delay = p['delay']
        self.jitter = p['jitter']
        self.keep_order = p['keep_order']
        # 'dropped' is what the relay is for: counted, not a warning.
        self.diagnostics = Diagnostics(
            self, counters=('received', 'published', 'dropped'), warn_counters=())
        for key in ('prefix', 'drop_probability', 'delay', 'jitter', 'seed'):
            self.diagnostics.set_value(key, p[key])
        self._queue = deque()  # (release time, sequence, stream, message), by release time
        self._cond = threading.Condition()
        self._stop = False
        self._sequence = 0
        for index, (topic, type_name) in enumerate(zip(p['topics'], p['types'])):
            msg_type = MESSAGE_TYPES[type_name]
            stream = _Stream(self.create_publisher(msg_type, p['prefix'] + topic, RELIABLE_QOS),
                             p['seed'] + index)
            self.create_subscription(msg_type, topic,
                                     lambda msg, stream=stream: self.on_message(stream, msg),
                                     RELIABLE_QOS)
            self.get_logger().info(
                f'{self.resolve_topic_name(topic)} -> {stream.publisher.topic_name}: drop '
                f'{self.drop_probability:g}, delay {self.delay:g} s + U(0, {self.jitter:g}) s, '
                f'seed {p["seed"] + index}')
        self._thread = threading.Thread(target=self._release_loop, name='relay', daemon=True)
        self._thread.start()

    def on_message(self, stream, msg):
        self.diagnostics.increment('received')
        drop = stream.rng.random() < self.drop_probability
        extra = stream.rng.uniform(0.0, self.jitter) if self.jitter > 0 else 0.0
        if drop:
            self.diagnostics.increment('dropped')
            return
        release = time.monotonic() + self.delay + extra
        with self._cond:
            if self.keep_order:
                release = max(release, stream.last_release)
            stream.last_release = release
            self._sequence += 1
            item = (release, self._sequence, stream, msg)
            if not self._queue or release >= self._queue[-1][0]:
                self._queue.append(item)
            else:  # another topic's (or, without keep_order, this one's) later message
                self._queue = deque(sorted([*self._queue, item], key=lambda i: i[:2]))
            self._cond.notify()

    def _release_loop(self):
        while True:
            with self._cond:
                while not self._stop and not self._queue:
                    self._cond.wait(0.1)
                if self._stop:
                    return
                release = self._queue[0][0]
                wait = release - time.monotonic()
                if wait > 0:
                    self._cond.wait(wait)  # a new earlier message or the stop wakes us
                    continue
                _, _, stream, msg = self._queue.popleft()
            try:
                stream.publisher.publish(msg)
            except Exception:  # noqa: BLE001 - the context went down under us: stopping
                if not self.context.ok():
                    return
                raise
            self.diagnostics.increment('published')

    def destroy_node(self):
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args=None):
    run_node(FaultRelay, args)


if __name__ == '__main__':
    main()
