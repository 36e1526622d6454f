"""What every sealab_ros node shares: parameters, main, QoS, diagnostics, stamps, input guards.

A node file uses it like this::

    PARAMETERS = [
        ParamSpec('rate_hz', 100.0, 'double', 'publish rate', low=1.0, high=1000.0, unit='Hz'),
        ParamSpec('mode', 'passive', 'string', 'damper law', choices=('passive', 'skyhook')),
    ]

    class Talker(Node):
        def __init__(self):
            super().__init__('talker')
            self.params = declare_validated_parameters(self, PARAMETERS)
            self.diagnostics = Diagnostics(self)
            ...

    def main(args=None):
        run_node(Talker, args)
"""

from dataclasses import dataclass, field
import atexit
import faulthandler
import math
import os
import signal
import sys
import threading
import time
import warnings

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sealab_ros.core.errors import InputError

EXIT_OK = 0
EXIT_BAD_INPUT = 2  # refused parameter, params file or input file: like a usage error

# Sensor streams: a late sample is worth less than the next one, so never block or resend.
SENSOR_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=50,
    durability=DurabilityPolicy.VOLATILE)
# Commands and truth: every sample counts (a recorder must not lose any). The depth is what
# a writer keeps for repairs: a UDP datagram lost under load is resent after the reader's NACK,
# which the writer's heartbeat prompts (3 s in Fast DDS, 100 ms in graph.graph_env's
# profiles); at depth 100 (1 s at 100 Hz) and the 3 s heartbeat the sample was gone by then and
# the recorder lost it (seen in test_faults), at 1000 (5 s at 200 Hz) it is not.
RELIABLE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
    durability=DurabilityPolicy.VOLATILE)
# /clock as rclpy's TimeSource subscribes to it (and rosbag2 publishes it): only the latest counts.
CLOCK_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.VOLATILE)
# Static information (vessel description, joint names): a late joiner still gets the last one.
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10,
    durability=DurabilityPolicy.VOLATILE)

DIAGNOSTICS_TOPIC = '/diagnostics'  # absolute: one health topic even for namespaced graphs
DIAGNOSTICS_PERIOD = 1.0  # s
# Counters a node starts with (all shown from the first report, so a zero is visible).
STANDARD_COUNTERS = (
    'received', 'published', 'rejected', 'dropped', 'timeouts', 'end_stop_hits', 'overruns')
# Counters whose growth during a report period makes the status WARN.
WARN_COUNTERS = ('rejected', 'dropped', 'timeouts', 'end_stop_hits', 'overruns')
MIN_RATE_FRACTION = 0.5  # below this share of the expected rate the status is ERROR
RATE_CHECK_GRACE = 3.0  # s after start before a low rate counts (discovery takes ~0.3 s)
# A warn counter growing again after this long quiet is a new problem: reported at once (a
# burst or a steady growth gives one early report, the 1 Hz reports tell the rest).
NEW_PROBLEM_GAP = 0.25  # s

_INT64_MIN = -2 ** 63
_INT64_MAX = 2 ** 63 - 1

_TYPES = {
    'bool': Parameter.Type.BOOL,
    'int': Parameter.Type.INTEGER,
    'integer': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE,
    'string': Parameter.Type.STRING,
    'bool_array': Parameter.Type.BOOL_ARRAY,
    'int_array': Parameter.Type.INTEGER_ARRAY,
    'integer_array': Parameter.Type.INTEGER_ARRAY,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}
_ARRAY_ELEMENT = {
    Parameter.Type.BOOL_ARRAY: Parameter.Type.BOOL,
    Parameter.Type.INTEGER_ARRAY: Parameter.Type.INTEGER,
    Parameter.Type.DOUBLE_ARRAY: Parameter.Type.DOUBLE,
    Parameter.Type.STRING_ARRAY: Parameter.Type.STRING,
}
_KIND = {
    Parameter.Type.BOOL: 'true or false',
    Parameter.Type.INTEGER: 'an integer',
    Parameter.Type.DOUBLE: 'a finite number',
    Parameter.Type.STRING: 'a string',
}


class ParameterError(InputError):
    """A refused parameter value: ``node /name: parameter p = value: allowed``."""

    def __init__(self, node_name, parameter, value, allowed):
        self.node_name = node_name
        self.parameter = parameter
        super().__init__(f'node {node_name}', f'parameter {parameter}', value, allowed)


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: name, default, type, description and what values are allowed.

    ``type_`` (named as in rclpy's Parameter) is one of 'bool', 'int', 'double', 'string' or
    their '_array' forms (None: taken from the default). Numbers may have an inclusive range
    ``[low, high]`` (either end may be None) and a ``step``; strings may have ``choices``.
    Doubles must always be finite. ``default=None`` makes the parameter required (it must
    come from a params file or ``-p``); array defaults cannot be empty lists, because rclpy
    takes an empty list for a byte array.
    ``read_only`` (the default) refuses changes after start-up, because nodes build their core
    objects from parameters once and a later change would silently do nothing; a node that
    re-reads a parameter at run time gives ``read_only=False``.
    """

    name: str
    default: object
    type_: str = None
    description: str = ''
    low: float = field(default=None, kw_only=True)
    high: float = field(default=None, kw_only=True)
    step: float = field(default=0, kw_only=True)
    choices: tuple = field(default=None, kw_only=True)
    unit: str = field(default='', kw_only=True)
    read_only: bool = field(default=True, kw_only=True)

    @property
    def ros_type(self):
        """The rclpy Parameter.Type of this parameter."""
        if self.type_ is None:
            if self.default is None:
                raise ValueError(f'parameter {self.name}: a required parameter needs a type_')
            return Parameter.Type.from_parameter_value(self.default)
        try:
            return _TYPES[self.type_]
        except KeyError:
            raise ValueError(
                f'parameter {self.name}: type {self.type_!r} is not one of '
                f'{sorted(_TYPES)}') from None

    def allowed(self):
        """Describe the allowed values in words, e.g. 'must be a finite number in [0, 10] (m)'."""
        ros_type = self.ros_type
        element = _ARRAY_ELEMENT.get(ros_type, ros_type)
        if self.choices is not None:
            text = 'one of ' + ', '.join(repr(c) for c in self.choices)
        else:
            text = _KIND.get(element, 'a value')
            if self.low is not None and self.high is not None:
                text += f' in [{self.low:g}, {self.high:g}]'
            elif self.low is not None:
                text += f' >= {self.low:g}'
            elif self.high is not None:
                text += f' <= {self.high:g}'
            if self.step:
                text += f' in steps of {self.step:g}'
        if ros_type in _ARRAY_ELEMENT:
            text = 'a list, each element ' + text
        return 'must be ' + text + (f' ({self.unit})' if self.unit else '')

    def accepts(self, value):
        """Return True if ``value`` (already of the declared type) is allowed."""
        if self.ros_type in _ARRAY_ELEMENT:
            return all(self._accepts_scalar(v) for v in value)
        return self._accepts_scalar(value)

    def descriptor(self):
        """Return the ParameterDescriptor that ``ros2 param describe`` shows and rclpy enforces."""
        ros_type = self.ros_type
        description = self.description + (f' [{self.unit}]' if self.unit else '')
        descriptor = ParameterDescriptor(
            name=self.name, type=ros_type.value, description=description,
            additional_constraints=self.allowed(), read_only=self.read_only)
        # rclpy applies ranges to scalars only; array elements are checked by accepts().
        if ros_type == Parameter.Type.DOUBLE and (self.low, self.high) != (None, None):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if self.low is None else float(self.low),
                to_value=math.inf if self.high is None else float(self.high),
                step=float(self.step))]
        elif ros_type == Parameter.Type.INTEGER and (self.low, self.high) != (None, None):
            descriptor.integer_range = [IntegerRange(
                from_value=_INT64_MIN if self.low is None else int(self.low),
                to_value=_INT64_MAX if self.high is None else int(self.high),
                step=int(self.step))]
        return descriptor

    def _accepts_scalar(self, value):
        if self.choices is not None:
            return value in self.choices
        if isinstance(value, (bool, str)):
            return True
        if not math.isfinite(value):
            return False
        if self.low is not None and value < self.low:
            return False
        if self.high is not None and value > self.high:
            return False
        if self.step and self.low is not None:
            steps = (value - self.low) / self.step
            return math.isclose(steps, round(steps), abs_tol=1e-9)
        return True


def declare_validated_parameters(node, specs, *, warn_unknown=True):
    """Declare ``specs`` on ``node``, validate them and return ``{name: value}``.

    Values come from the default or an override (``--ros-args -p`` or ``--params-file``).
    A value that is out of range, not finite, not among the choices or of the wrong type
    raises ParameterError naming the node, the parameter, the value and what is allowed;
    rclpy's own range refusal at declare time is turned into the same message. An integer
    given for a double (``rate_hz: 100`` in YAML) is accepted as that number. Later changes
    (``ros2 param set``) of non-read-only parameters get the same checks.
    ``warn_unknown`` logs overrides the node has not declared (likely typos in a params
    file); a node that declares parameters in several calls passes False to all but the last.
    """
    specs = [s if isinstance(s, ParamSpec) else ParamSpec(**s) for s in specs]
    values = {}
    for spec in specs:
        values[spec.name] = _declare_one(node, spec)
    by_name = {spec.name: spec for spec in specs}
    node.add_on_set_parameters_callback(
        lambda parameters: _check_parameter_change(node, by_name, parameters))
    if warn_unknown:
        _warn_unknown_overrides(node)
    return values


def _declare_one(node, spec):
    name = node.get_fully_qualified_name()
    try:
        value = node.declare_parameter(spec.name, _typed_default(spec), spec.descriptor()).value
    except InvalidParameterValueException:
        raise ParameterError(name, spec.name, _override(node, spec), spec.allowed()) from None
    except InvalidParameterTypeException:
        given = _override(node, spec)
        as_double = _int_as_double(spec, given)
        if as_double is None:
            raise ParameterError(name, spec.name, given, spec.allowed()) from None
        try:
            value = node.declare_parameter(
                spec.name, as_double, spec.descriptor(), ignore_override=True).value
        except InvalidParameterValueException:
            raise ParameterError(name, spec.name, given, spec.allowed()) from None
    if value is None:
        raise ParameterError(name, spec.name, None, 'is required (no default): ' + spec.allowed())
    if spec.ros_type in _ARRAY_ELEMENT:
        value = list(value)
    if not spec.accepts(value):
        raise ParameterError(name, spec.name, value, spec.allowed())
    return value


def _typed_default(spec):
    """Return the default as rclpy must see it: rclpy takes the parameter's type from it."""
    if spec.default is None:
        return spec.ros_type  # required: declared by type, the value must come from outside
    default = spec.default
    if spec.ros_type == Parameter.Type.DOUBLE and isinstance(default, int) \
            and not isinstance(default, bool):
        default = float(default)
    elif spec.ros_type == Parameter.Type.DOUBLE_ARRAY and isinstance(default, (list, tuple)):
        default = [float(v) for v in default]
    elif isinstance(default, tuple):
        default = list(default)
    if Parameter.Type.from_parameter_value(default) != spec.ros_type:
        # Also an empty list: rclpy reads it as a byte array (use default=None instead).
        raise ValueError(f'parameter {spec.name}: default {spec.default!r} is not of type '
                         f'{spec.ros_type.name}')
    return default


def _override(node, spec):
    # rclpy keeps the overrides (from -p and --params-file) in this attribute only.
    override = getattr(node, '_parameter_overrides', {}).get(spec.name)
    if override is None:
        return spec.default
    value = override.value
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'typecode') \
        else value


def _int_as_double(spec, value):
    """Return ``value`` as float(s) if it is an integer given for a double, else None."""
    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)
    if spec.ros_type == Parameter.Type.DOUBLE and is_int(value):
        return float(value)
    if spec.ros_type == Parameter.Type.DOUBLE_ARRAY and isinstance(value, list) \
            and value and all(is_int(v) for v in value):
        return [float(v) for v in value]
    return None


def _check_parameter_change(node, by_name, parameters):
    for parameter in parameters:
        spec = by_name.get(parameter.name)
        if spec is None or parameter.type_ != spec.ros_type:
            continue  # not ours, or a type change that rclpy itself refuses
        value = parameter.value
        if spec.ros_type in _ARRAY_ELEMENT:
            value = list(value)
        if not spec.accepts(value):
            error = ParameterError(
                node.get_fully_qualified_name(), spec.name, value, spec.allowed())
            return SetParametersResult(successful=False, reason=str(error))
    return SetParametersResult(successful=True)


def _warn_unknown_overrides(node):
    overrides = getattr(node, '_parameter_overrides', {})
    unknown = sorted(n for n in overrides
                     if not node.has_parameter(n) and not n.startswith('qos_overrides.'))
    if unknown:
        node.get_logger().warning(
            f'ignoring parameters this node does not have (typo?): {", ".join(unknown)}')


#: Environment variable that picks the executor of single-threaded nodes.
EXECUTOR_VARIABLE = 'SEALAB_EXECUTOR'
EXECUTORS = ('events', 'single')
SPIN_SLICE = 0.5  # s: longest one spin call blocks; a stop or a finished run ends it sooner


def make_executor(multithreaded=False):
    """The executor a node spins in: ``SEALAB_EXECUTOR`` = events (default) or single.

    rclpy's EventsExecutor (C++, rclpy.experimental) dispatches each ready entity as rmw
    reports it; SingleThreadedExecutor rebuilds and scans the whole wait set in Python on every
    wake, which measured ~1.4 ms of CPU per wake for a node with a dozen entities: the
    largest cost of a lockstep period. EventsExecutor takes no guard conditions: a thread that
    finishes a node's Future wakes it with ``wake_executor``.
    """
    if multithreaded:
        return MultiThreadedExecutor()
    choice = os.environ.get(EXECUTOR_VARIABLE, 'events') or 'events'
    if choice not in EXECUTORS:
        raise InputError(f'environment variable {EXECUTOR_VARIABLE}', 'value', choice,
                         ' or '.join(EXECUTORS))
    if choice == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


class SealabNode(Node):
    """A Node whose publishers and subscriptions register no middleware (QoS) events unless a
    caller asks for them.

    rclpy gives each one default incompatible-QoS and incompatible-type handlers. Under the
    pinned rmw_fastrtps (8.4.3) an executor (un)registering such an event's callback takes the
    event's mutex and then the DDS reader's or writer's, while a DDS thread reporting a match
    takes them the other way round (an AB-BA deadlock, ros2/rmw_fastrtps#890, fixed upstream in
    2026). At a stop, when every peer leaves at once, a main thread caught there holds the
    GIL, which freezes the stop watchdog too: the likeliest cause (not reproduced) of a CI graph
    node that stopped on neither SIGINT nor SIGTERM. Without the events there is nothing to
    (un)register. The incompatible-QoS warning is still logged by the other side of a mismatch
    (``ros2 topic echo`` has it).
    """

    def create_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None,
                         **kwargs):
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(
            msg_type, topic, qos_profile, event_callbacks=event_callbacks, **kwargs)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *,
                            event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(
            msg_type, topic, callback, qos_profile, event_callbacks=event_callbacks, **kwargs)


def wake_executor(node):
    """Make the executor spinning ``node`` look at its futures again (from any thread)."""
    executor = node.executor
    if executor is not None:
        try:
            executor.wake()
        except Exception:  # noqa: BLE001 - the executor is being shut down already
            pass


def run_node(node_factory, args=None, *, multithreaded=False):
    """Run one node as a program and leave through ``sys.exit`` with its exit code.

    ``node_factory()`` builds the node after ``rclpy.init(args=args)``. A ParameterError or
    InputError (or an unreadable params file) prints one line on stderr and exits 2, with no
    traceback. Ctrl-C, SIGTERM or a shutdown from outside end the spin cleanly: the node is
    destroyed (its ``destroy_node`` closes files), rclpy shut down, exit 0. A node that ends
    by itself (a run of fixed duration) sets ``self.finished = rclpy.task.Future()`` in its
    constructor and later ``self.finished.set_result(exit_code)``. Any other exception is a
    bug: it propagates with its traceback (exit 1) after the same clean-up.
    """
    sys.exit(_run_node(node_factory, args, multithreaded))


def _run_node(node_factory, args, multithreaded):
    program = _program_name(node_factory)
    if threading.current_thread() is threading.main_thread():
        # A stop signal sets _STOP (checked between spin slices) and rclpy's own handler shuts
        # the context down; neither raises KeyboardInterrupt inside a callback, which
        # EventsExecutor logs as a FATAL callback exception.
        _STOP.clear()
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _note_stop_signal)
        _start_stop_watchdog(program)
        dump_stacks_on_signal()
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as error:
        # rcl refuses a missing or malformed --params-file here.
        print(f'{program}: error: cannot start: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_OK
    node = None
    executor = None
    try:
        try:
            node = node_factory()
        except InputError:
            raise
        except Exception:
            if not rclpy.ok():
                return EXIT_OK  # a stop signal arrived while the node was being built
            raise
        executor = make_executor(multithreaded)
        executor.add_node(node)
        finished = getattr(node, 'finished', None)
        # Spin in bounded slices: EventsExecutor.spin() without a timeout busy-waits (a
        # core per node, measured), with one it sleeps in rmw.
        while rclpy.ok() and not _STOP.is_set() and not (
                finished is not None and finished.done()):
            if finished is None:
                executor.spin_once(timeout_sec=SPIN_SLICE)
            else:
                executor.spin_until_future_complete(finished, timeout_sec=SPIN_SLICE)
        if finished is None or not finished.done():
            return EXIT_OK
        return int(finished.result() or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_OK
    except InputError as error:
        print(f'{program}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except _rclpy.RCLError:
        # A stop signal shut the context down between two spins (the executor then fails to
        # build its wait set): that is a clean stop, not a crash.
        if not rclpy.ok():
            return EXIT_OK
        raise
    finally:
        _ignore_sigint()  # a second Ctrl-C must not interrupt closing a bag
        # Not for a node refused at start (none built, nothing published): its exit code is
        # the answer, and the watchdog's SIGTERM ended one loaded CI run with -15, not 2,
        # while the interpreter was garbage-collecting.
        if node is not None and threading.current_thread() is threading.main_thread():
            _arm_teardown_watchdog(program)
        # A spin interrupted between taking a message and running its callback leaves rclpy's
        # handler coroutine un-awaited; Python would warn about it at exit. Harmless.
        warnings.filterwarnings(
            'ignore', message="coroutine 'Executor._make_handler", category=RuntimeWarning)
        if executor is not None:
            executor.shutdown()
        if node is not None:
            _wait_for_acks(node)
            node.destroy_node()
        rclpy.try_shutdown()


#: Longest wait (s) at a node's stop for its matched readers to acknowledge what it published.
STOP_ACK_TIMEOUT = 0.5


def _wait_for_acks(node, timeout=STOP_ACK_TIMEOUT):
    """Bounded wait, at a stop, until every matched reader has acknowledged each of the node's
    publishers' samples: a reliable volatile sample still in flight when the writer is destroyed
    is lost (the recorder missed the last IMU message of a run). Readers already gone are no
    longer matched and cost nothing."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    try:
        for publisher in list(node.publishers):
            left = deadline - time.monotonic()
            if left <= 0:
                return
            publisher.wait_for_all_acked(Duration(seconds=left))
    except Exception:  # noqa: BLE001 - a context already shut down: nothing left to deliver
        return


def _program_name(node_factory):
    argv0 = sys.argv[0] if sys.argv else ''
    if argv0 and argv0 not in ('-c', '-m'):
        return argv0.rsplit('/', 1)[-1]
    return getattr(node_factory, '__name__', 'node')


_STOP = threading.Event()
#: Longest a node may take from a stop signal to its exit before the watchdog ends it (s).
#: Below the launcher's 5 s SIGINT grace: one IMU node of a CI graph run hung past SIGINT and
#: SIGTERM (cause unknown; no output), and the launcher's SIGKILL failed the run.
STOP_WATCHDOG_TIMEOUT = 3.0


def _start_stop_watchdog(program, timeout=STOP_WATCHDOG_TIMEOUT):
    """A daemon thread that ends the process ``timeout`` s after SIGINT or SIGTERM if it
    is still running, after printing every thread's stack (where the stop hung).

    The signal reaches the thread through ``signal.set_wakeup_fd``, written by the C-level
    handler: a main thread stuck in a C call never runs the Python handler, but the pipe gets
    the signal's number all the same.
    """
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    try:
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    except ValueError:   # not the main thread of the main interpreter
        os.close(read_fd)
        os.close(write_fd)
        return
    threading.Thread(target=_stop_watchdog, args=(read_fd, program, timeout),
                     name='stop-watchdog', daemon=True).start()


def _stop_watchdog(read_fd, program, timeout):
    stops = (signal.SIGINT, signal.SIGTERM)
    while True:
        data = os.read(read_fd, 64)
        if not data:
            return
        hits = [signum for signum in data if signum in stops]
        if hits:
            break
    time.sleep(timeout)
    name = signal.Signals(hits[0]).name
    try:
        sys.stderr.write(f'{program}: still running {timeout:g} s after {name}; its threads:\n')
        sys.stderr.flush()
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.write(f'{program}: leaving without the rest of its clean-up (exit 0: what it '
                         'published went out before the stop)\n')
        sys.stderr.flush()
    finally:
        os._exit(EXIT_OK)


#: Signal on which a node prints every thread's Python stack (the launcher sends it to a node
#: that did not stop on SIGTERM, before its SIGKILL).
STACK_DUMP_SIGNAL = signal.SIGUSR1
#: Longest a node's clean-up (executor, acknowledgements, node and rclpy teardown) may take
#: before its teardown watchdog ends it (s): after the stop watchdog's STOP_WATCHDOG_TIMEOUT
#: (which cannot run while a C call holds the GIL), within the launcher's 5 s SIGINT grace.
TEARDOWN_TIMEOUT = 3.5
STACK_DUMP_PAUSE = 0.3  # s for the stacks to come out before the SIGTERM
_TEARDOWN_WATCHER = '''
import os, select, signal, sys, time
parent, timeout, program, dump, pause = (int(sys.argv[1]), float(sys.argv[2]), sys.argv[3],
                                         int(sys.argv[4]), float(sys.argv[5]))
if not select.select([sys.stdin], [], [], timeout)[0]:  # readable: the node exited (EOF)
    os.write(2, (program + ': still in its clean-up ' + sys.argv[2] + ' s after its stop '
                 '(the middleware teardown); its threads:\\n').encode())
    os.kill(parent, dump)
    time.sleep(pause)
    os.write(2, (program + ': ending it with SIGTERM: what it published went out before '
                 'its stop\\n').encode())
    os.kill(parent, signal.SIGTERM)
'''


def _arm_teardown_watchdog(program, timeout=TEARDOWN_TIMEOUT):
    """Start a watcher process that ends this one with SIGTERM, after asking it for its
    stacks, if it is still running ``timeout`` s from now; this process exiting disarms it
    (the watcher's stdin, a pipe whose only write end is here, closes).

    For a clean-up stuck in a C call that holds the GIL, where no Python thread (the stop
    watchdog) can run: one CI listener hung so in rclpy's ``Node.destroy_node``, in the rcl
    node's destruction, after its publishers and subscriptions were gone. SIGTERM goes back
    to its default action here, which the kernel carries out without the process; the
    launcher takes a node ended by SIGTERM as stopped. A node that cannot start the watcher
    (no fork) does without.
    """
    _, write_fd = _start_watcher(_TEARDOWN_WATCHER, f'{timeout:g}', program,
                                 str(int(STACK_DUMP_SIGNAL)), f'{STACK_DUMP_PAUSE:g}')
    if write_fd is None:
        return
    # write_fd stays open, never closed here: the process's exit is what closes it.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start_watcher(script, *args):
    """(Popen, write fd) of a watcher process ``python -I -S -c script <this pid> args...``
    whose stdin is a pipe with its only write end here (None, None without fork): this
    process's exit, or closing the fd, gives the watcher EOF."""
    import subprocess
    read_fd, write_fd = os.pipe()
    try:
        process = subprocess.Popen([sys.executable, '-I', '-S', '-c', script, str(os.getpid()),
                                    *args], stdin=read_fd, stdout=subprocess.DEVNULL,
                                   close_fds=True)
    except OSError:
        os.close(write_fd)
        return None, None
    finally:
        os.close(read_fd)
    return process, write_fd


#: A loop that must keep going (the plant's in sim and real time) and makes no progress for
#: STALL_REPORT_AFTER s of wall time has its stacks printed, once per stall (StallWatcher):
#: in one CI run the plant's real-time loop stood still for 2 s after a peer's SIGKILL, and
#: nothing said where. Beats are sent at most every STALL_BEAT_INTERVAL s.
STALL_REPORT_AFTER = 1.0
STALL_BEAT_INTERVAL = 0.1
_STALL_WATCHER = '''
import os, select, sys
parent, after, program, dump = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], int(sys.argv[4])
stalled = False
while True:
    if select.select([0], [], [], after)[0]:
        if not os.read(0, 4096):
            break                                   # the node exited: its end of the pipe closed
        if stalled:
            os.write(2, (program + ': going again\\n').encode())
        stalled = False
    elif not stalled:
        os.write(2, (program + ': no progress for ' + sys.argv[2]
                     + ' s; its threads:\\n').encode())
        try:
            os.kill(parent, dump)
        except OSError:                             # gone meanwhile
            break
        stalled = True
'''


class StallWatcher:
    """Prints a loop's stacks when it stalls. The loop calls :meth:`beat` every iteration; a
    watcher process sends STACK_DUMP_SIGNAL (faulthandler's C handler, which needs no GIL:
    :func:`dump_stacks_on_signal`) when no beat came for ``after`` s, once per stall, and
    says when the loop goes again. The watcher ends when this process does (its stdin is a
    pipe whose only write end is here), or as soon as the interpreter starts to exit: its
    teardown is not the loop (on a loaded machine it took over 0.5 s and was reported as a
    stall, 'Garbage-collecting'). Without fork it does nothing."""

    def __init__(self, program, after=STALL_REPORT_AFTER):
        self._last = -math.inf
        self.process, self._fd = _start_watcher(_STALL_WATCHER, f'{after:g}', program,
                                                str(int(STACK_DUMP_SIGNAL)))
        if self._fd is not None:
            os.set_blocking(self._fd, False)
            atexit.register(self.close)

    def beat(self):
        """The loop made progress (cheap: one write per STALL_BEAT_INTERVAL)."""
        now = time.monotonic()
        if self._fd is None or now - self._last < STALL_BEAT_INTERVAL:
            return
        self._last = now
        try:
            os.write(self._fd, b'.')
        except (BlockingIOError, BrokenPipeError):   # a full pipe, or the watcher gone
            pass

    def close(self):
        """Stop watching (the watcher exits)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def dump_stacks_on_signal(signum=STACK_DUMP_SIGNAL):
    """Print every thread's stack on stderr when ``signum`` arrives. faulthandler's handler
    is C and needs no GIL: it also reports a process whose main thread is stuck in a C call
    that holds the GIL, which the stop watchdog (a Python thread) cannot."""
    try:
        faulthandler.register(signum, all_threads=True, chain=False)
    except (RuntimeError, ValueError):  # no usable stderr (closed fd)
        pass


def _note_stop_signal(signum, frame):
    """Python side of a stop signal: end the spin loop at its next slice."""
    _STOP.set()


def _ignore_sigint():
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class Diagnostics:
    """Publish a node's counters as diagnostic_msgs/DiagnosticArray on /diagnostics at 1 Hz.

    Counters are a dict of names any callback may ``increment``; the report carries every
    counter, the message rate (the growth of ``rate_counter`` per second over the last
    period) and a level:

    - ERROR if ``fault(message)`` was called (until ``clear_fault()``), or if
      ``expected_rate`` is given and, after a grace of RATE_CHECK_GRACE seconds, the rate
      fell below MIN_RATE_FRACTION of it (a stalled input or an overloaded node);
    - WARN if any of ``warn_counters`` grew during the last period;
    - OK otherwise.

    The timer runs on the steady clock, so health is reported even when /clock stops. A new
    problem is reported at once, not up to a period later: a warn counter growing after
    NEW_PROBLEM_GAP without growth, and a fault(), publish an extra report (its counts and rate
    cover the period so far; it does not start a new period).
    """

    def __init__(self, node, *, name=None, hardware_id='', period=DIAGNOSTICS_PERIOD,
                 counters=STANDARD_COUNTERS, warn_counters=WARN_COUNTERS,
                 rate_counter='received', expected_rate=None):
        self._node = node
        self._name = name or f'{node.get_name()}: counters'
        self._hardware_id = hardware_id or node.get_fully_qualified_name()
        self._warn_counters = tuple(warn_counters)
        self._rate_counter = rate_counter
        self._expected_rate = expected_rate
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(counters, 0)
        self._values = {}
        self._probes = {}
        self._fault = ''
        self._started = time.monotonic()
        self._last_time = self._started
        self._last_counts = dict(self._counts)
        self._last_growth = {}  # warn counter -> monotonic time it last grew
        self._publisher = node.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._timer = node.create_timer(
            period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def increment(self, counter, n=1):
        """Add ``n`` to a named counter (created on first use)."""
        with self._lock:
            self._counts[counter] = self._counts.get(counter, 0) + n
            early = False
            if counter in self._warn_counters:
                now = time.monotonic()
                last = self._last_growth.get(counter)
                self._last_growth[counter] = now
                early = last is None or now - last >= NEW_PROBLEM_GAP
        if early:
            self._publish_early()

    def count(self, counter):
        """Return the current value of a counter (0 if never incremented)."""
        with self._lock:
            return self._counts.get(counter, 0)

    def set_value(self, key, value):
        """Report an extra key/value (e.g. the vessel file in use) in every status."""
        with self._lock:
            self._values[key] = value

    def set_probe(self, key, read):
        """Report ``key`` as what ``read()`` returns at each report: a live figure such as a
        publisher's matched subscriptions, which a test or an operator waits on."""
        with self._lock:
            self._probes[key] = read

    def fault(self, message):
        """Report ERROR, with ``message``, until the fault is cleared."""
        with self._lock:
            new = self._fault != str(message)
            self._fault = str(message)
        if new:
            self._publish_early()

    def clear_fault(self):
        """Stop reporting a fault set by fault()."""
        with self._lock:
            self._fault = ''

    def status(self, new_period=True):
        """Build the DiagnosticStatus for the period since the last report, and start a new one
        (unless ``new_period`` is False: an early report)."""
        now = time.monotonic()
        with self._lock:
            counts = dict(self._counts)
            values = dict(self._values)
            probes = dict(self._probes)
            fault = self._fault
            elapsed = max(now - self._last_time, 1e-9)
            grown = {k: counts[k] - self._last_counts.get(k, 0) for k in self._warn_counters
                     if counts.get(k, 0) > self._last_counts.get(k, 0)}
            rate = (counts.get(self._rate_counter, 0)
                    - self._last_counts.get(self._rate_counter, 0)) / elapsed
            if new_period:
                self._last_time = now
                self._last_counts = counts
        level, message = DiagnosticStatus.OK, 'ok'
        if grown:
            level = DiagnosticStatus.WARN
            message = ', '.join(f'{k} +{n}' for k, n in grown.items()) + \
                f' in the last {elapsed:.1f} s'
        # An early report's partial period says nothing about the rate.
        low_rate = (new_period and self._expected_rate is not None
                    and now - self._started > RATE_CHECK_GRACE
                    and rate < MIN_RATE_FRACTION * self._expected_rate)
        if low_rate:
            level = DiagnosticStatus.ERROR
            message = (f'{self._rate_counter} rate {rate:.1f} Hz is below '
                       f'{MIN_RATE_FRACTION:g} x the expected {self._expected_rate:g} Hz')
        if fault:
            level, message = DiagnosticStatus.ERROR, fault
        pairs = [('message rate (Hz)', f'{rate:.2f}')]
        pairs += [(k, str(v)) for k, v in counts.items()]
        pairs += [(k, str(v)) for k, v in values.items()]
        pairs += [(k, str(read())) for k, read in probes.items()]   # outside the lock: rclpy
        return DiagnosticStatus(
            level=level, name=self._name, message=message, hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in pairs])

    def publish(self, new_period=True):
        """Publish one report now (the timer calls this every period)."""
        array = DiagnosticArray(status=[self.status(new_period)])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)

    def wait_for_delivery(self, timeout=1.0):
        """Wait (bounded) until every report so far reached its reliable subscribers: for a
        node about to exit after a fault(), whose last report must not die with it."""
        from rclpy.duration import Duration
        try:
            return self._publisher.wait_for_all_acked(Duration(seconds=timeout))
        except Exception:  # noqa: BLE001 - a context already shut down: nothing to wait for
            return False

    def _publish_early(self):
        try:
            self.publish(new_period=False)
        except Exception:  # noqa: BLE001 - only a context already shut down is expected
            if rclpy.ok(context=self._node.context):
                raise


def stamp_to_sec(stamp):
    """Return a builtin_interfaces/Time (or an rclpy Time) as float seconds."""
    nanoseconds = getattr(stamp, 'nanoseconds', None)
    if nanoseconds is not None:
        return nanoseconds * 1e-9
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(seconds):
    """Return float seconds as builtin_interfaces/Time (nanosec always in [0, 1e9))."""
    if not math.isfinite(seconds):
        raise ValueError(f'a stamp must be a finite number of seconds, got {seconds!r}')
    sec = math.floor(seconds)
    nanosec = round((seconds - sec) * 1e9)  # split first: keeps ns precision for large times
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=int(sec), nanosec=int(nanosec))


#: Magnitudes no sensor, sea or damper of these craft reaches (SI units): a finite value beyond
#: one is refused like a NaN, since it would poison a state just as well (1000 g; 1000 rad/s;
#: a 100 m elevation or stroke; 1000 m/s).
IMPLAUSIBLE = {'acceleration': 1.0e4, 'angular_rate': 1.0e3, 'elevation': 1.0e2,
               'displacement': 1.0e2, 'velocity': 1.0e3}


def reject_nonfinite(values, diagnostics=None, counter='rejected', bound=None):
    """Return ``values`` as a new float array if every element is finite (and, with ``bound``,
    a scalar or one per element, no larger in magnitude), else None.

    Call it on anything from a message before it enters a state: one NaN, or one 1e300, would
    poison an integrator or a filter for the rest of the run. A refusal is counted in
    ``diagnostics``.
    """
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        array = None
    bad = array is None or not np.all(np.isfinite(array))
    if not bad and bound is not None:
        bad = bool(np.any(np.abs(array) > np.asarray(bound, dtype=float)))
    if bad:
        if diagnostics is not None:
            diagnostics.increment(counter)
        return None
    return array


# Every graph node takes the scenario it runs; declared once here so all nodes say the same.
SCENARIO_PARAMETER = ParamSpec('scenario', None, 'string',
                               'scenario name in config/scenarios or a YAML path')


def load_node_scenario(node):
    """Declare the ``scenario`` parameter on ``node`` and return (scenario, its model)."""
    name = declare_validated_parameters(node, [SCENARIO_PARAMETER], warn_unknown=False)[
        'scenario']
    scenario = node_scenario(node, name)
    return scenario, scenario.model()


def node_scenario(node, name):
    """The Scenario of ``node``'s ``scenario`` parameter; a missing or empty one is refused
    as that parameter of that node (a bad file's own fields name the file)."""
    from sealab_ros.core.scenario import load_scenario
    where = f'node {node.get_fully_qualified_name()}'
    if not str(name).strip():
        raise InputError(where, 'parameter scenario', name,
                         'must be a scenario name in config/scenarios or a YAML path')
    try:
        return load_scenario(name)
    except InputError as error:
        if error.field != 'file':
            raise
        raise InputError(where, 'parameter scenario', name,
                         f'{error.allowed} ({error.source})') from None
