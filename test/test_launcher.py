"""The launcher and the node helpers of sealab_ros.nodes.common, with real nodes and topics.

Nodes are the small rclpy scripts in test/fixtures, run by sealab_ros.launcher in separate
processes on a domain of their own (see ros_test_utils). Every wait is bounded and every
process is ended in a finally.
"""

import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest

from ros_test_utils import fixture, process_gone, ros_env, start_launcher, use_dds_env, wait_for

RUN_TIMEOUT = 30.0  # s: the most any launcher run here may take
READY_TIMEOUT = 15.0  # s: nodes up and the first message across (~1 s here)
STOP_TIMEOUT = 10.0  # s: launcher and every node gone after a stop signal


def run_to_end(nodes, env, **options):
    """Run a launcher to its end; return (exit code, process) with the output collected."""
    run = start_launcher(nodes, env, **options)
    try:
        code = run.wait(RUN_TIMEOUT)
        assert code is not None, f'launcher still running after {RUN_TIMEOUT} s:\n{run.text()}'
        assert_all_gone(run)
        return code, run
    finally:
        run.cleanup()


def assert_all_gone(run):
    pids = run.started_pids()
    wait_for(lambda: all(process_gone(p) for p in pids.values()), STOP_TIMEOUT)
    left = [name for name, pid in pids.items() if not process_gone(pid)]
    assert not left, f'still running: {left}\n{run.text()}'


def node_lines(run, name):
    return [line for line in run.lines() if line.startswith(f'[{name}] ')]


# The launcher alone: plain executables, no ROS.

def test_stop_escalates_to_sigkill_within_bounds(tmp_path):
    start = time.monotonic()
    code, run = run_to_end(
        [('stubborn', fixture('stubborn.py'), [], {})], ros_env(log_dir=tmp_path),
        duration=1.0, sigint_timeout=0.5, sigterm_timeout=0.5)
    text = run.text()
    assert code == 1, text
    assert 'did not stop within 0.5 s of SIGINT: sending SIGTERM' in text
    assert ('did not stop within 0.5 s of SIGTERM: asking for their stacks (SIGUSR1), '
            'then sending SIGKILL') in text
    assert 'stubborn had to be killed' in text
    assert '[stubborn] stubborn ready' in text
    assert time.monotonic() - start < 10.0


def test_node_that_cannot_start_fails_the_run(tmp_path):
    code, run = run_to_end(
        [('ghost', '/nonexistent/ghost', [], {})], ros_env(log_dir=tmp_path))
    assert code == 1
    assert '[launcher] cannot start ghost' in run.text()


def test_not_required_node_may_end_and_finishing_node_ends_run(tmp_path):
    code, run = run_to_end(
        [('echo', 'echo', [], {'arguments': ['hello from echo'], 'required': False}),
         ('sleeper', 'sleep', [], {'arguments': ['1'], 'finishes': True})],
        ros_env(log_dir=tmp_path))
    assert code == 0, run.text()
    assert '[echo] hello from echo' in run.lines('out')
    assert 'echo exited with code 0 (not required: the others go on)' in run.text()
    assert 'sleeper finished' in run.text()


# Real nodes on a domain of their own.

@pytest.mark.ros
@pytest.mark.parametrize('executor', ['events', 'single'])
def test_finishing_node_ends_run_with_zero_and_logs_are_prefixed(tmp_path, executor):
    code, run = run_to_end(
        [('talker', fixture('talker.py'), [], {}),
         ('listener', fixture('listener.py'), ['-p', 'finish_after_messages:=20'],
          {'finishes': True})],
        ros_env(log_dir=tmp_path, extra={'SEALAB_EXECUTOR': executor}))
    assert code == 0, run.text()
    assert any('talker ready' in line for line in node_lines(run, 'talker'))
    assert any('heard 20 messages' in line for line in node_lines(run, 'listener'))
    assert '[launcher] listener finished: stopping talker' in run.text()
    cpu = re.search(r'cpu seconds per node during the run: talker ([0-9.]+), '
                    r'listener ([0-9.]+)', run.text())
    assert cpu is not None, run.text()
    assert 0.0 < float(cpu.group(1)) < 60.0 and 0.0 < float(cpu.group(2)) < 60.0


@pytest.mark.ros
def test_unknown_executor_is_refused_with_exit_2(tmp_path):
    code, run = run_to_end([('talker', fixture('talker.py'), [], {})],
                           ros_env(log_dir=tmp_path, extra={'SEALAB_EXECUTOR': 'fastest'}))
    text = run.text()
    assert code == 2, text
    assert "SEALAB_EXECUTOR" in text and "'fastest'" in text and 'events or single' in text
    assert 'Traceback' not in text


@pytest.mark.ros
def test_crashed_node_is_reported_and_ends_run_with_its_code(tmp_path):
    code, run = run_to_end(
        [('crasher', fixture('crasher.py'), [], {}),
         ('listener', fixture('listener.py'), [], {})],
        ros_env(log_dir=tmp_path))
    text = run.text()
    assert code == 3, text
    assert '[launcher] crasher exited unexpectedly with code 3' in text
    assert 'stopping listener' in text
    assert 'Traceback' not in text


def stop_a_hung_talker(tmp_path, param, ready, timeout=STOP_TIMEOUT):
    """Start a talker told to hang (``param``), SIGINT it once ``ready`` is printed; return
    (launcher exit code, seconds from the SIGINT to the end, launcher text), all gone."""
    run = start_launcher([('talker', fixture('talker.py'), ['-p', param], {})],
                         ros_env(log_dir=tmp_path))
    try:
        assert run.wait_for_output(ready, READY_TIMEOUT), run.text()
        stopped_at = time.monotonic()
        run.signal(signal.SIGINT)
        code = run.wait(timeout)
        took = time.monotonic() - stopped_at
        assert_all_gone(run)
        return code, took, run.text()
    finally:
        run.cleanup()


@pytest.mark.ros
def test_a_node_hung_in_its_stop_is_ended_by_its_watchdog_with_its_stacks(tmp_path):
    from sealab_ros.nodes.common import STOP_WATCHDOG_TIMEOUT
    code, took, text = stop_a_hung_talker(tmp_path, 'hang_on_stop:=true', 'talker ready')
    assert code == 0, text
    assert 'talker hanging in destroy_node' in text
    assert f'still running {STOP_WATCHDOG_TIMEOUT:g} s after SIGINT; its threads:' in text
    assert 'in destroy_node' in text, text     # the stack shows where it hung
    assert 'sending SIGTERM' not in text       # inside the launcher's SIGINT grace
    assert STOP_WATCHDOG_TIMEOUT <= took < STOP_TIMEOUT, took


@pytest.mark.ros
def test_a_clean_up_hung_holding_the_gil_is_ended_by_the_teardown_watchdog(tmp_path):
    """A clean-up stuck in a C call that keeps the GIL (a CI listener hung so in rclpy's
    Node.destroy_node) freezes the stop watchdog thread; the watcher process started at the
    clean-up asks for the stacks and ends the node with SIGTERM, inside the SIGINT grace."""
    from sealab_ros.nodes.common import STACK_DUMP_PAUSE, TEARDOWN_TIMEOUT
    code, took, text = stop_a_hung_talker(tmp_path, 'hang_holding_gil:=true', 'talker ready')
    assert code == 0, text
    assert 'talker hanging in destroy_node, holding the GIL' in text
    assert 'still running' not in text, text  # the Python watchdog could not run
    assert f'still in its clean-up {TEARDOWN_TIMEOUT:g} s after its stop' in text, text
    assert 'in destroy_node' in text, text    # the stack says where it hung
    assert 'ending it with SIGTERM' in text, text
    assert 'sending SIGTERM' not in text, text  # inside the launcher's SIGINT grace
    assert TEARDOWN_TIMEOUT + STACK_DUMP_PAUSE <= took < STOP_TIMEOUT, took


@pytest.mark.ros
def test_a_node_hung_holding_the_gil_prints_its_stacks_before_its_sigkill(tmp_path):
    """Hung so in a callback, before any clean-up: neither watchdog runs, and the launcher's
    stack request reaches faulthandler's C handler all the same before the SIGKILL."""
    from sealab_ros.launcher import SIGTERM_TIMEOUT
    code, _, text = stop_a_hung_talker(tmp_path, 'hang_holding_gil_after:=5',
                                       'talker hanging in on_timer',
                                       timeout=STOP_TIMEOUT + SIGTERM_TIMEOUT)
    assert code == 1, text
    assert 'still running' not in text and 'still in its clean-up' not in text, text
    assert 'asking for their stacks (SIGUSR1), then sending SIGKILL' in text, text
    assert 'in on_timer' in text, text
    assert 'talker had to be killed' in text, text


@pytest.mark.ros
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_to_launcher_stops_every_node_cleanly(tmp_path, signum):
    run = start_launcher(
        [('talker', fixture('talker.py'), [], {}),
         ('listener', fixture('listener.py'), [], {})],
        ros_env(log_dir=tmp_path))
    try:
        assert run.wait_for_output('heard first message', READY_TIMEOUT), run.text()
        assert len(run.started_pids()) == 2
        run.signal(signum)
        code = run.wait(STOP_TIMEOUT)
        text = run.text()
        assert code == 0, text
        assert_all_gone(run)
        assert f'[launcher] got {signum.name}: stopping talker, listener' in text
        assert 'sending SIGTERM' not in text  # both stopped on the first SIGINT
        assert 'Traceback' not in text
    finally:
        run.cleanup()


@pytest.mark.ros
def test_out_of_range_parameter_from_params_file_exits_2_with_a_clear_message(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('talker:\n  ros__parameters:\n    rate_hz: 5000.0\n')
    # The talker runs as a module (module:function), the way the package's nodes are run.
    env = ros_env(log_dir=tmp_path)
    env['PYTHONPATH'] += os.pathsep + str(Path(fixture('talker.py')).parent.parent)
    code, run = run_to_end(
        [('talker', 'fixtures.talker:main', ['--params-file', str(params)], {}),
         ('listener', fixture('listener.py'), [], {})],
        env)
    text = run.text()
    assert code == 2, text
    expected = ('node /talker: parameter rate_hz = 5000.0: '
                'must be a finite number in [1, 1000] (Hz)')
    assert [line for line in node_lines(run, 'talker') if 'error' in line] == [
        f'[talker] talker: error: {expected}']
    assert 'Traceback' not in text
    assert 'talker exited unexpectedly with code 2' in text


@pytest.mark.ros
def test_diagnostics_are_published_with_counters_and_levels(tmp_path):
    code, run = run_to_end(
        [('talker', fixture('talker.py'), ['-p', 'nan_every:=5'], {}),
         ('listener', fixture('listener.py'), [], {}),
         ('diag_echo', fixture('diag_echo.py'),
          ['-p', 'watch:=[talker,listener]', '-p', 'reports:=2'], {'finishes': True})],
        ros_env(log_dir=tmp_path))
    assert code == 0, run.text()
    reports = [json.loads(line.split('DIAG ', 1)[1])
               for line in node_lines(run, 'diag_echo') if 'DIAG ' in line]
    by_node = {r['node']: r for r in reports}  # the last report of each
    assert set(by_node) == {'talker', 'listener'}, run.text()
    expected_keys = {'message rate (Hz)', 'received', 'published', 'rejected', 'dropped',
                     'timeouts', 'end_stop_hits', 'overruns'}
    for report in by_node.values():
        assert expected_keys <= set(report['values']), report
    talker, listener = by_node['talker'], by_node['listener']
    assert talker['level'] == 0 and talker['message'] == 'ok'
    assert int(talker['values']['published']) > 0
    assert float(talker['values']['message rate (Hz)']) > 10.0
    assert talker['hardware_id'] == '/talker'
    # Every 5th message is NaN: refused before it counts, and the status says so.
    assert int(listener['values']['received']) > 0
    assert int(listener['values']['rejected']) > 0
    assert listener['level'] == 1 and 'rejected +' in listener['message']


# The parameter helpers in-process, each test in a context of its own.

@pytest.fixture
def make_node(monkeypatch, tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    use_dds_env(monkeypatch, ros_env(log_dir=tmp_path))
    made = []

    def make(*ros_args, node_class=Node):
        context = Context()
        rclpy.init(args=['checker', '--ros-args', *ros_args], context=context)
        node = node_class('checker', context=context)
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def specs():
    from sealab_ros.nodes.common import ParamSpec
    return [
        ParamSpec('rate_hz', 100.0, 'double', 'rate', low=1.0, high=1000.0, unit='Hz'),
        ParamSpec('gain', 1.0, 'double', 'a gain without range', read_only=False),
        ParamSpec('mode', 'passive', 'string', 'law', choices=('passive', 'skyhook'),
                  read_only=False),
        ParamSpec('strokes', [0.1, 0.2], 'double_array', 'limits', low=0.0, high=0.5,
                  unit='m'),
        ParamSpec('count', 3, 'int', 'how many', low=1, high=10),
    ]


def declare(node):
    from sealab_ros.nodes.common import declare_validated_parameters
    return declare_validated_parameters(node, specs())


@pytest.mark.ros
def test_parameters_default_and_integer_for_double(make_node):
    assert declare(make_node()) == {
        'rate_hz': 100.0, 'gain': 1.0, 'mode': 'passive', 'strokes': [0.1, 0.2], 'count': 3}
    values = declare(make_node('-p', 'rate_hz:=200', '-p', 'strokes:=[0, 0]'))
    assert values['rate_hz'] == 200.0 and isinstance(values['rate_hz'], float)
    assert values['strokes'] == [0.0, 0.0]


BAD_PARAMETERS = [
    ('rate_hz:=0.5', 'parameter rate_hz = 0.5: must be a finite number in [1, 1000] (Hz)'),
    ('rate_hz:=fast', "parameter rate_hz = 'fast': must be a finite number in [1, 1000] (Hz)"),
    ('gain:=.nan', 'parameter gain = nan: must be a finite number'),
    ('mode:=active', "parameter mode = 'active': must be one of 'passive', 'skyhook'"),
    ('strokes:=[0.1, 0.9]', 'parameter strokes = [0.1, 0.9]: must be a list, each element '
                            'a finite number in [0, 0.5] (m)'),
    ('count:=11', 'parameter count = 11: must be an integer in [1, 10]'),
]


@pytest.mark.ros
@pytest.mark.parametrize('override, message', BAD_PARAMETERS,
                         ids=[override for override, _ in BAD_PARAMETERS])
def test_bad_parameter_names_node_parameter_value_and_range(make_node, override, message):
    from sealab_ros.nodes.common import ParameterError
    with pytest.raises(ParameterError) as raised:
        declare(make_node('-p', override))
    assert str(raised.value) == f'node /checker: {message}'


@pytest.mark.ros
def test_required_parameter_and_integer_default_for_double(make_node):
    from sealab_ros.nodes.common import declare_validated_parameters, ParameterError, ParamSpec
    required = [ParamSpec('bag', None, 'string', 'bag to play'),
                ParamSpec('gain', 0, 'double', 'an integer default for a double')]
    values = declare_validated_parameters(make_node('-p', 'bag:=run.mcap'), required)
    assert values == {'bag': 'run.mcap', 'gain': 0.0}
    assert isinstance(values['gain'], float)
    with pytest.raises(ParameterError) as raised:
        declare_validated_parameters(make_node(), required)
    assert str(raised.value) == (
        'node /checker: parameter bag = None: is required (no default): must be a string')


@pytest.mark.ros
def test_parameter_changes_at_run_time_get_the_same_checks(make_node):
    from rclpy.parameter import Parameter
    node = make_node()
    declare(node)
    results = node.set_parameters([
        Parameter('mode', value='active'), Parameter('gain', value=math.inf),
        Parameter('mode', value='skyhook'), Parameter('rate_hz', value=50.0)])
    assert [r.successful for r in results] == [False, False, True, False]
    assert "parameter mode = 'active'" in results[0].reason
    assert 'read-only' in results[3].reason
    assert node.get_parameter('mode').value == 'skyhook'


def test_stamps_round_trip_and_reject_nonfinite():
    from builtin_interfaces.msg import Time

    from sealab_ros.nodes.common import reject_nonfinite, sec_to_stamp, stamp_to_sec

    assert sec_to_stamp(1.9999999999) == Time(sec=2, nanosec=0)
    assert sec_to_stamp(1_700_000_000.25) == Time(sec=1_700_000_000, nanosec=250_000_000)
    assert stamp_to_sec(Time(sec=3, nanosec=500_000_000)) == 3.5
    with pytest.raises(ValueError):
        sec_to_stamp(math.nan)
    assert reject_nonfinite([1.0, 2.0]).tolist() == [1.0, 2.0]
    assert reject_nonfinite([1.0, math.nan]) is None
    assert reject_nonfinite(['a']) is None


@pytest.mark.ros
def test_sealab_nodes_register_no_middleware_events_unless_asked(make_node):
    """rclpy's default QoS-event handlers are what the pinned rmw can deadlock on at a stop
    (SealabNode's docstring); a sealab node has none, a plain rclpy node has them."""
    from rclpy.event_handler import PublisherEventCallbacks
    from std_msgs.msg import Float64

    from sealab_ros.nodes.common import RELIABLE_QOS, SealabNode
    node = make_node(node_class=SealabNode)
    publisher = node.create_publisher(Float64, 'chatter', RELIABLE_QOS)
    subscription = node.create_subscription(Float64, 'chatter', lambda m: None, RELIABLE_QOS)
    assert publisher.event_handlers == [] and subscription.event_handlers == []
    # rclpy's own publisher of the node (parameter events) goes through the same method.
    assert all(p.event_handlers == [] for p in node.publishers), list(node.publishers)
    asked = node.create_publisher(Float64, 'asked', RELIABLE_QOS, event_callbacks=(
        PublisherEventCallbacks(incompatible_qos=lambda event: None,
                                use_default_callbacks=False)))
    assert len(asked.event_handlers) == 1
    plain = make_node().create_publisher(Float64, 'chatter', RELIABLE_QOS)
    assert len(plain.event_handlers) >= 1


def test_a_stalled_loop_prints_its_stacks_once_and_says_when_it_goes_again():
    """StallWatcher (the plant's sim and real-time loop): a loop that beats, stands still for
    1.5 s and beats again gets one stack dump naming where it stood, then 'going again'; the
    watcher ends with the process, and the interpreter's teardown (here 1 s) is not reported
    (on a loaded machine it once was: a third dump, 'Garbage-collecting')."""
    import textwrap
    script = textwrap.dedent('''
        import atexit, time
        from sealab_ros.nodes.common import StallWatcher, dump_stacks_on_signal
        atexit.register(time.sleep, 1.0)     # a slow teardown after the loop: not a stall
        dump_stacks_on_signal()
        watcher = StallWatcher('looper', after=0.5)
        print(watcher.process.pid, flush=True)

        def stalled_period():
            time.sleep(1.5)
        for _ in range(2):
            for _ in range(30):
                watcher.beat()
                time.sleep(0.02)
            stalled_period()
        watcher.beat()
        time.sleep(0.2)
    ''')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=30)
    err = proc.stderr
    assert proc.returncode == 0, err
    assert err.count('looper: no progress for 0.5 s; its threads:') == 2, err
    assert err.count('looper: going again') == 2, err
    assert err.count('in stalled_period') == 2, err
    assert 'Traceback' not in err, err
    watcher_pid = int(proc.stdout.split()[0])
    assert wait_for(lambda: process_gone(watcher_pid), 5.0), 'the watcher outlived its process'


def test_a_diagnostics_probe_is_read_at_each_report(make_node):
    """set_probe reports what its callable returns when the status is built, not when set."""
    from sealab_ros.nodes.common import Diagnostics
    node = make_node()
    diag = Diagnostics(node)
    live = [0]
    diag.set_probe('subscribers', lambda: live[0])
    diag.set_value('fixed', 'a')
    values = {kv.key: kv.value for kv in diag.status().values}
    assert (values['subscribers'], values['fixed']) == ('0', 'a')
    live[0] = 2
    values = {kv.key: kv.value for kv in diag.status().values}
    assert values['subscribers'] == '2'
