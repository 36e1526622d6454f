"""Faults the graph survives: killed nodes, lost and delayed messages, a diverging plant.

Graph tests run the scenario's graph (graph_nodes) under the launcher, on a domain of their own
(ros_env), with an in-process rclpy peer on the same domain that records /diagnostics, the
damper commands and the plant's truth with their wall arrival times. Kills are SIGKILL of one
node's pid as the launcher reports it; ``respawn`` (``sealab run --keep-going``) starts it
again. Every wait is bounded and every process is ended in a finally.
"""
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml

from ros_test_utils import (init_isolated_context, most_steal_since, next_domain_id, REPO_ROOT,
                            ros_env, start_launcher, steal_per_cpu, wait_for)
from sealab_ros.bag.reader import open_bag
from sealab_ros.core.scenario import scenario_path
from sealab_ros.graph import graph_nodes

pytestmark = pytest.mark.ros

LAW_DAMPING = 500.0        # the controller's passive law in these runs (N s/m)
FALLBACK_DAMPING = 294.0   # the vessel's nominal damping: the controller's and plant's fallback
#: The plant's report of a killed controller, by its own measure: CI of bfa7266 read 1032 ms,
#: the plant saying 'stale for 1.01 s' where its command_stale_timeout is 0.25 s: its loop did
#: not reach the check for about 0.75 s after the kill (a stall, not the timeout; not found).
#: The controller's report of a killed estimator waits for the simulated clock to move as well:
#: CI of 917d6bd read 1010 ms (0.5 s stale_timeout), with simulated time advancing only 1.44 s
#: in the 2 s after the kill, where runs alone read 500-511 ms and 1.74-1.99 s; CI of 55c0d8b
#: read 1020 ms for the estimator's report of the killed IMU (simulated time 0.63 s in 2 s).
#: The same stall after a peer's SIGKILL, seen only inside the whole suite: the bound for all.
#: CI of f7b2efa caught it in the plant, blocked over 1 s in a publish to the killed reader; the
#: nodes then had Fast DDS shared memory, which the tests' DDS set-up no longer gives them
#: (sealab_ros.graph.localhost_only_env). Kept at 1.5 s until CI runs show the stall is gone.
STALLED_LOSS_REPORT_BOUND = 1.5   # s, wall time from a kill to the /diagnostics report of the loss
STARTUP_TIMEOUT = 60.0     # s for the graph (8 processes on 2 loaded cores) to be steady
REJOIN_TIMEOUT = 30.0      # s for a respawned node to start and take part again
STOP_TIMEOUT = 30.0        # s for the launcher to stop the graph and the bag to close
RUN_TIMEOUT = 120.0        # s for a whole `sealab run`
OUTPUT_PERIOD = 0.01       # s between truth messages (output_rate 100 Hz)
NS_PER_S = 1_000_000_000
CONTROL_RATE = 100.0       # Hz in the kill test


def write_scenario(tmp_path, name, **changes):
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    raw.update({'ramp_time': 0.5, 'control': {'law': 'passive', 'c': LAW_DAMPING}}, **changes)
    path = os.path.join(tmp_path, f'{name}.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


def launcher_nodes(specs):
    """NodeSpecs as the launch_driver fixture takes them."""
    return [(s.name, s.target, list(s.ros_args),
             {'finishes': s.finishes, 'required': s.required, 'respawn': s.respawn,
              'stop_last': s.stop_last})
            for s in specs]


class Peer:
    """An in-process rclpy node on its own context and domain, spun by a background thread.

    Keeps every /diagnostics status as (arrival, node, level, message, values), every damper
    command as (arrival, stamp, effort) and every cabin truth message as (arrival, stamp),
    twice: from a reliable reader (``truth``) and from a best-effort one (``truth_live``).
    A reliable reader delivers in order, so one datagram lost under load holds back every later
    sample until the writer's next heartbeat (3 s in Fast DDS) brings its repair; whether the
    plant integrates on through a kill is read from the best-effort stream, which does not wait.
    """

    def __init__(self, domain, monkeypatch):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from sealab_ros.nodes.common import DIAGNOSTICS_QOS, RELIABLE_QOS, SENSOR_QOS
        self.rclpy = rclpy
        self.context = init_isolated_context(domain, monkeypatch)
        self.node = rclpy.create_node('fault_peer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Diagnostics on a node and thread of their own: their arrival times must not wait
        # behind the 200 messages per second of commands and truth.
        self.diag_node = rclpy.create_node('fault_peer_diagnostics', context=self.context)
        self.diag_executor = SingleThreadedExecutor(context=self.context)
        self.diag_executor.add_node(self.diag_node)
        self.lock = threading.Lock()
        self.statuses, self.commands, self.truth, self.truth_live = [], [], [], []
        self.diag_node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                           DIAGNOSTICS_QOS)
        self.node.create_subscription(JointState, '/damper/command', self._on_command,
                                      RELIABLE_QOS)
        self.node.create_subscription(Odometry, '/plant/platform/odom',
                                      lambda m: self._on_truth(m, self.truth), RELIABLE_QOS)
        self.node.create_subscription(Odometry, '/plant/platform/odom',
                                      lambda m: self._on_truth(m, self.truth_live), SENSOR_QOS)
        self._running = True
        self.threads = [threading.Thread(target=self._spin, args=(e,), daemon=True)
                        for e in (self.executor, self.diag_executor)]
        for thread in self.threads:
            thread.start()

    def _spin(self, executor):
        while self._running and self.context.ok():
            executor.spin_once(timeout_sec=0.02)

    def _on_diag(self, msg):
        now = time.monotonic()
        with self.lock:
            for status in msg.status:
                level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                self.statuses.append((now, status.name.split(':', 1)[0], level, status.message,
                                      {kv.key: kv.value for kv in status.values}))

    def _on_command(self, msg):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.lock:
            self.commands.append((time.monotonic(), stamp, list(msg.effort)))

    def _on_truth(self, msg, into):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.lock:
            into.append((time.monotonic(), stamp))

    def first_status(self, node, since, predicate, timeout):
        """The first status of ``node`` arriving after ``since`` that satisfies ``predicate``."""
        def find():
            with self.lock:
                for status in self.statuses:
                    if status[0] > since and status[1] == node and predicate(status):
                        return status
            return None
        return wait_for(find, timeout)

    def first_command(self, since, damping, timeout):
        def find():
            with self.lock:
                for command in self.commands:
                    if command[0] > since and np.allclose(command[2], damping):
                        return command
            return None
        return wait_for(find, timeout)

    def recent(self, node, n=8):
        """The last ``n`` statuses of ``node`` (for failure messages)."""
        with self.lock:
            return [s for s in self.statuses if s[1] == node][-n:]

    def counter_rate(self, node, counter, after):
        """Growth per second of a counter between the last two reports of ``node`` heard
        after ``after`` (inf until there are two)."""
        with self.lock:
            reports = [s for s in self.statuses if s[1] == node and s[0] > after]
        if len(reports) < 2 or reports[-1][0] - reports[-2][0] < 0.5:
            return math.inf
        (t0, *_, v0), (t1, *_, v1) = reports[-2], reports[-1]
        return (int(v1[counter]) - int(v0[counter])) / (t1 - t0)

    def truth_between(self, start, end, live=True):
        with self.lock:
            return [t for t in (self.truth_live if live else self.truth) if start < t[0] <= end]

    def close(self):
        self._running = False
        for thread in self.threads:
            thread.join(timeout=5.0)
        for executor, node in ((self.executor, self.node),
                               (self.diag_executor, self.diag_node)):
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def peer_and_env(monkeypatch, tmp_path):
    domain = next_domain_id()
    peer = Peer(domain, monkeypatch)
    try:
        yield peer, ros_env(domain, log_dir=tmp_path)
    finally:
        peer.close()


def current_pid(run, name, not_pid=None, timeout=REJOIN_TIMEOUT):
    """The pid the launcher last reported for ``name`` (other than ``not_pid``)."""
    return wait_for(lambda: (lambda pid: pid if pid not in (None, not_pid) else None)(
        run.started_pids().get(name)), timeout)


def kill_and_time_report(peer, pid, node, predicate):
    """SIGKILL ``pid``; return (kill time, seconds to the first matching status of ``node``)."""
    steal_before = steal_per_cpu()
    killed_at = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    status = peer.first_status(node, killed_at, predicate, timeout=5.0)
    assert status is not None, f'no /diagnostics report from {node} after the kill'
    print(f'{node} reported {status[3]!r} {status[4].get("commands", status[4].get("mode"))}'
          f' {(status[0] - killed_at) * 1e3:.0f} ms after the kill (steal time up to '
          f'{most_steal_since(steal_before) * 1e3:.0f} ms on a CPU meanwhile)')
    return killed_at, status[0] - killed_at


def assert_plant_integrates(peer, killed_at, run, window=2.0):
    """Simulated time goes on after a kill: the plant does not wait for the dead node. On a
    stall the message carries the graph's output: the plant's StallWatcher prints its stacks
    there after STALL_REPORT_AFTER s without progress."""
    wait_for(lambda: time.monotonic() > killed_at + window, window + 1.0)
    stamps = [s for _, s in peer.truth_between(killed_at, killed_at + window)]
    advanced = stamps[-1] - stamps[0] if stamps else 0.0
    held = [s for _, s in peer.truth_between(killed_at, killed_at + window, live=False)]
    print(f'simulated time advanced {advanced:.2f} s in the {window:g} s after the kill '
          f'({len(stamps)} truth messages best effort, {len(held)} reliable)')
    # Real time; an overloaded machine (load 9 on 2 cores) slows the whole graph, not to this.
    plant_output = '\n'.join(line for line in run.text().splitlines()
                             if line.startswith('[vessel_plant]'))
    assert advanced >= 0.2 * window, (
        f'simulated time advanced {advanced:.2f} s in {window:g} s wall after the kill '
        f'({len(stamps)} best-effort and {len(held)} reliable truth messages); the plant\'s '
        f'last reports: {peer.recent("vessel_plant", 3)}; its output:\n{plant_output[-6000:]}')
    assert np.all(np.diff(stamps) > 0)


def test_killed_nodes_are_reported_fall_back_and_rejoin(tmp_path, peer_and_env, capsys):
    """SIGKILL the estimator, the controller and the cabin IMU in turn, in real time."""
    peer, env = peer_and_env
    # 100 Hz control and the two IMUs the estimator uses: 2 cores shared with other tests.
    scenario = write_scenario(tmp_path, 'faults', duration=300.0, time_mode='real',
                              control_rate=CONTROL_RATE, imus=['platform_imu', 'pontoon_left_imu'])
    bag = os.path.join(tmp_path, 'faults.mcap')
    _, _, specs = graph_nodes(scenario, bag=bag, respawn=True)
    run = start_launcher(launcher_nodes(specs), env)
    measured = {}
    try:
        ok = peer.first_command(0.0, LAW_DAMPING, STARTUP_TIMEOUT)
        assert ok is not None, f'no law command within {STARTUP_TIMEOUT} s:\n{run.text()[-4000:]}'
        time.sleep(1.0)  # the whole loop in its steady state

        # 1. The estimator: the controller's input goes stale, it commands the fallback.
        pid = current_pid(run, 'state_estimator')
        killed_at, delay = kill_and_time_report(
            peer, pid, 'damper_controller',
            lambda s: s[2] == 1 and s[4].get('mode', '').startswith('stale'))
        measured['state_estimator'] = delay
        fallback = peer.first_command(killed_at, FALLBACK_DAMPING, timeout=3.0)
        assert fallback is not None, 'the controller did not fall back to passive damping'
        assert_plant_integrates(peer, killed_at, run)
        new_pid = current_pid(run, 'state_estimator', not_pid=pid)
        assert new_pid is not None, 'the estimator was not started again'
        back = peer.first_status('damper_controller', killed_at,
                                 lambda s: s[4].get('mode') == 'ok', REJOIN_TIMEOUT)
        assert back is not None, 'the controller never had input again'
        assert peer.first_command(back[0] - 1.0, LAW_DAMPING, 5.0) is not None

        # 2. The controller: the plant's commands go stale, it applies the passive damping.
        time.sleep(1.0)
        pid = current_pid(run, 'damper_controller')
        killed_at, delay = kill_and_time_report(
            peer, pid, 'vessel_plant',
            lambda s: s[2] == 1 and s[4].get('commands', '').startswith('stale'))
        measured['damper_controller'] = delay
        assert_plant_integrates(peer, killed_at, run)
        new_pid = current_pid(run, 'damper_controller', not_pid=pid)
        assert new_pid is not None, 'the controller was not started again'
        resumed = peer.first_command(killed_at + 0.5, LAW_DAMPING, REJOIN_TIMEOUT)
        assert resumed is not None, 'the restarted controller sent no law command'
        assert peer.first_status('vessel_plant', resumed[0],
                                 lambda s: s[4].get('commands') == 'ok', 5.0) is not None

        # 3. The cabin IMU: the estimator goes on predict-only, the commands keep coming.
        time.sleep(1.0)
        pid = current_pid(run, 'imu_platform_imu')
        killed_at, delay = kill_and_time_report(
            peer, pid, 'state_estimator',
            lambda s: s[2] == 1 and 'predict_only' in s[3])
        measured['imu_platform_imu'] = delay
        assert peer.first_command(killed_at + 0.5, LAW_DAMPING, 3.0) is not None, \
            'the estimator on predict-only should still drive the law'
        assert_plant_integrates(peer, killed_at, run)
        new_pid = current_pid(run, 'imu_platform_imu', not_pid=pid)
        assert new_pid is not None, 'the IMU was not started again'
        # Rejoined: most stamps have their cabin IMU again (while it was dead, none had).
        quiet = wait_for(lambda: peer.counter_rate(
            'state_estimator', 'predict_only', after=killed_at + 2.0) < 0.2 * CONTROL_RATE,
            REJOIN_TIMEOUT)
        assert quiet, ('the estimator never had the cabin IMU again',
                       peer.recent('state_estimator'))
    finally:
        run.signal(signal.SIGINT)
        code = run.wait(STOP_TIMEOUT)
        run.cleanup()
    with capsys.disabled():
        print('\ntime from SIGKILL to the /diagnostics report: '
              + ', '.join(f'{k} {v * 1e3:.0f} ms' for k, v in measured.items()))
    assert code == 0, run.text()[-4000:]
    for node, delay in measured.items():
        assert delay <= STALLED_LOSS_REPORT_BOUND, (node, delay)
    # The recorder went on through all three faults: the truth has no gap.
    bag_file = open_bag(bag)
    stamps = bag_file.columns('/plant/platform/odom')['stamp']
    steps = np.round(np.diff(stamps) / OUTPUT_PERIOD)
    assert np.all(steps == 1), f'gaps in the recorded truth before {stamps[1:][steps != 1]}'
    assert stamps[-1] - stamps[0] > 10.0
    commands = bag_file.columns('/damper/command')['effort']
    assert np.any(np.isclose(commands, FALLBACK_DAMPING).all(axis=1))
    assert np.any(np.isclose(commands, LAW_DAMPING).all(axis=1))


# -- message loss and delay --------------------------------------------------------------------

DROP_PROBABILITY = 0.1
JITTER = 0.02              # s
FAULTY_TOPICS = {          # estimator input -> relay message type
    'imu/platform_imu': 'Imu',
    'imu/pontoon_left_imu': 'Imu',
    'sensors/stroke': 'JointState',
}
LOSSY_RATE = 50.0          # Hz control and output
LOSSY_DURATION = 7.0       # s simulated
LOSSY_RTF = 0.5            # sim mode at half speed: the graph and the relay on 2 shared cores
SETTLED = 2.0              # s: after the ramp and the filter's start
STATE_FILTER_OUT = 'state_filter'   # namespace of the second estimator's outputs


def with_relays(specs):
    """The graph with a fault_relay in front of the estimators' inputs, and a second estimator
    running the 'state' filter on the same faulty inputs (outputs under state_filter/)."""
    remaps = []
    for topic in FAULTY_TOPICS:
        remaps += ['-r', f'{topic}:=faulty/{topic}']
    out = []
    for spec in specs:
        if spec.name == 'state_estimator':
            spec = spec.__class__(spec.name, spec.target, tuple(spec.ros_args) + tuple(remaps))
            args = list(spec.ros_args)
            # Its own node name: the graph names the estimator in its arguments, and the
            # first __node remap is the one that counts.
            named = args.index('__node:=state_estimator')
            del args[named - 1:named + 1]
            second = [a.replace('filter:=heave', 'filter:=state') for a in args]
            out.append(spec.__class__('state_estimator_state', spec.target, tuple(second) + (
                '-r', '__node:=state_estimator_state',
                '-r', f'estimate/odom:={STATE_FILTER_OUT}/estimate/odom',
                '-r', f'estimate/suspension:={STATE_FILTER_OUT}/estimate/suspension')))
        out.append(spec)
    out.append(spec.__class__('fault_relay', 'sealab_ros.nodes.fault_relay', (
        '-p', f'topics:=[{", ".join(FAULTY_TOPICS)}]',
        '-p', f'types:=[{", ".join(FAULTY_TOPICS.values())}]', '-p', 'prefix:=faulty/',
        '-p', f'drop_probability:={DROP_PROBABILITY}', '-p', f'jitter:={JITTER}',
        '-p', 'seed:=1')))
    return out


def last_statuses(bag):
    """{node: (level, message, values)} of the last /diagnostics status of each node."""
    last = {}
    for _, _, _, msg in bag.messages(['/diagnostics']):
        for status in msg.status:
            last[status.name.split(':', 1)[0]] = (status.level, status.message,
                                                  {kv.key: kv.value for kv in status.values})
    return last


@pytest.fixture(scope='module')
def lossy_run(tmp_path_factory):
    """One sim-mode run of the graph with 10 % of the sensor messages dropped, 20 ms jitter."""
    tmp_path = tmp_path_factory.mktemp('lossy')
    env = ros_env(next_domain_id(), log_dir=tmp_path)
    scenario = write_scenario(tmp_path, 'lossy', duration=LOSSY_DURATION, time_mode='sim',
                              control_rate=LOSSY_RATE, output_rate=LOSSY_RATE,
                              imus=['platform_imu', 'pontoon_left_imu'])
    bag_path = os.path.join(tmp_path, 'lossy.mcap')
    _, _, specs = graph_nodes(scenario, bag=bag_path, extra_params={
        'state_estimator': {'filter': 'heave'},
        'vessel_plant': {'real_time_factor': LOSSY_RTF}})
    run = start_launcher(launcher_nodes(with_relays(specs)), env)
    try:
        code = run.wait(RUN_TIMEOUT)
    finally:
        run.cleanup()
    return code, run.text(), bag_path


def relative_errors(bag, prefix=''):
    """rms(estimate - truth) / rms(truth motion) of heave, heave rate and stroke after SETTLED."""
    estimate = bag.columns(f'{prefix}/estimate/odom')
    stroke_estimate = bag.columns(f'{prefix}/estimate/suspension')
    for column in ('pose.pose.position.z', 'twist.twist.linear.z', 'pose.covariance'):
        assert np.all(np.isfinite(estimate[column])), column
    assert np.all(np.isfinite(stroke_estimate['position']))
    truth, stroke_truth = bag.columns('/plant/platform/odom'), bag.columns('/plant/suspension')
    errors = {}
    for name, est, true, field in (
            ('heave', estimate, truth, 'pose.pose.position.z'),
            ('heave rate', estimate, truth, 'twist.twist.linear.z'),
            ('stroke', stroke_estimate, stroke_truth, 'position')):
        common, est_i, true_i = np.intersect1d(np.round(est['stamp'], 6),
                                               np.round(true['stamp'], 6), return_indices=True)
        settled = common > SETTLED
        assert settled.sum() > 0.5 * (LOSSY_DURATION - SETTLED) * LOSSY_RATE, name
        e, t = est[field][est_i][settled], true[field][true_i][settled]
        if e.ndim == 2:   # the stroke of suspension_left, the one the estimator fuses
            e, t = e[:, 0], t[:, 0]
        errors[name] = float(np.sqrt(np.mean((e - t) ** 2)) / np.std(t))
    return errors


def fault_free_errors(bag, accel_noise, anchor_std):
    """The same errors for the heave filter fed the recorded inputs before the relay, all of
    them, in stamp order: what the estimator achieves without the faults."""
    from sealab_ros.core.heave_filter import HeaveEstimator, HeaveFilter
    period_ns = int(round(NS_PER_S / LOSSY_RATE))
    events = []
    for topic, name in (('/imu/platform_imu', 'cabin'), ('/imu/pontoon_left_imu', 'unsprung')):
        c = bag.columns(topic)
        events += [(int(round(s * NS_PER_S)), name, f)
                   for s, f in zip(c['stamp'], c['linear_acceleration.z'])]
    c = bag.columns('/sensors/stroke')
    events += [(int(round(s * NS_PER_S)), 'stroke', p[0]) for s, p in zip(c['stamp'],
                                                                          c['position'])]
    events.sort(key=lambda e: e[0])
    estimator = HeaveEstimator(HeaveFilter(1.0 / LOSSY_RATE, accel_noise, 0.001, anchor_std),
                               period_ns, 2)
    out = []
    for event in events:
        out += estimator.add(*event) or []
    stamps = np.array([o.stamp_ns for o in out]) / NS_PER_S
    truth, stroke_truth = bag.columns('/plant/platform/odom'), bag.columns('/plant/suspension')
    errors = {}
    for name, values, true, field in (
            ('heave', [o.x[0] for o in out], truth, 'pose.pose.position.z'),
            ('heave rate', [o.x[1] for o in out], truth, 'twist.twist.linear.z'),
            ('stroke', [o.stroke for o in out], stroke_truth, 'position')):
        common, est_i, true_i = np.intersect1d(np.round(stamps, 6), np.round(true['stamp'], 6),
                                               return_indices=True)
        settled = common > SETTLED
        t = true[field][true_i][settled]
        t = t[:, 0] if t.ndim == 2 else t
        e = np.asarray(values)[est_i][settled]
        errors[name] = float(np.sqrt(np.mean((e - t) ** 2)) / np.std(t))
    return errors


def lossy_run_ended_cleanly(code, text):
    """The lossy run's launcher exit: 0, or 1 where the only node that had to be killed is
    the test's own fault_relay. That relay has been seen once, in 5 clean-clone CI runs, to
    ignore SIGINT and SIGTERM at the end of the run (its release thread publishing while
    rclpy shuts down; not understood yet). The graph's own nodes must all stop cleanly."""
    if code == 0:
        return True
    killed = set(re.findall(r'\[launcher\] (\S+) had to be killed', text))
    trouble = re.findall(r'\[launcher\] (\S+) (?:stopped with|could not be stopped|exited '
                         r'unexpectedly)', text)
    return (code == 1 and killed == {'fault_relay'} and not trouble
            and 'vessel_plant finished' in text)


def test_loop_stays_stable_and_estimator_consistent_with_lost_and_late_messages(lossy_run):
    code, text, bag_path = lossy_run
    # The plant ran to its end: no divergence, no stall.
    assert lossy_run_ended_cleanly(code, text), text[-4000:]
    bag = open_bag(bag_path)
    last = last_statuses(bag)
    relay = last['fault_relay'][2]
    share = int(relay['dropped']) / max(int(relay['received']), 1)
    assert 0.065 < share < 0.135, relay   # 10 % of ~1000 messages: 3 sigma is 2.8 %
    estimator = last['state_estimator'][2]
    processed, predict_only = int(estimator['published']), int(estimator['predict_only'])
    print(f'\nrelay dropped {relay["dropped"]} of {relay["received"]}; estimator: {processed} '
          f'stamps, {predict_only} predict-only, {estimator["dropped"]} inputs never came, '
          f'{estimator["out_of_order"]} came too late')
    assert processed > 0.9 * LOSSY_DURATION * LOSSY_RATE
    # A stamp keeps its three inputs with probability 0.9^3 = 0.73: 27 % predict-only from the
    # drops; late inputs (20 ms jitter, a loaded machine) may add some, not most.
    assert 0.15 * processed < predict_only < 0.5 * processed
    errors = relative_errors(bag)
    reference = fault_free_errors(bag, float(estimator['accel_noise']),
                                  float(estimator['anchor_std']))
    print('rms error / rms motion, faults: ' + ', '.join(
        f'{k} {v:.3f} (fault-free {reference[k]:.3f})' for k, v in errors.items()))
    # The stroke is what the filter observes well (the potentiometer row) and what the damper
    # law reads: lost and late inputs may at most double its fault-free error (plus 5 % of the
    # motion). The absolute heave is observed only through the anchor pseudo-measurements; a
    # step without its IMU input is a zero-input prediction with extra process noise, so its
    # error grows more: at most three times the fault-free error plus 10 % of the motion.
    assert errors['stroke'] < min(2.0 * reference['stroke'] + 0.05, 0.5), errors
    for name in ('heave', 'heave rate'):
        assert errors[name] < 3.0 * reference[name] + 0.1, (name, errors, reference)
    heave = bag.columns('/estimate/odom')['pose.pose.position.z']
    assert np.max(np.abs(heave)) < 1.0   # the cabin's heave in this sea is 0.09 m rms
    commands = bag.columns('/damper/command')['effort']
    law_share = np.mean(np.isclose(commands, LAW_DAMPING).all(axis=1))
    assert law_share > 0.9, law_share    # the controller was not starved into its fallback


def test_state_filter_stays_consistent_with_lost_and_late_messages(lossy_run):
    code, text, bag_path = lossy_run
    assert lossy_run_ended_cleanly(code, text), text[-4000:]
    bag = open_bag(bag_path)
    errors = relative_errors(bag, prefix='/' + STATE_FILTER_OUT)
    print('state filter: rms error / rms motion ' + str(errors))
    # What the filter fuses directly stays tight under loss and jitter.
    assert errors['stroke'] < 0.5, errors
    assert errors['heave rate'] < 0.5, errors
    # The absolute heave is only weakly observed (accelerations plus the stroke): in this 7 s
    # run it is dominated by the filter's start-up transient, measured 0.36 and 1.23 of the
    # motion in two runs (issue 5). What must hold is that it never diverges again (it reached
    # 1e45 m when the commanded damping was fed back as an input).
    heave = bag.columns(f'/{STATE_FILTER_OUT}/estimate/odom')['pose.pose.position.z']
    assert np.max(np.abs(heave)) < 1.0, np.max(np.abs(heave))


# -- divergence --------------------------------------------------------------------------------

def numeric_columns(bag):
    """Every numeric column of every topic of a bag, as (topic, column name, array)."""
    for topic in bag.topics:
        for key, values in bag.columns(topic).items():
            if np.issubdtype(values.dtype, np.number):
                yield topic, key, values


def test_diverging_plant_stops_the_run_cleanly_with_a_readable_bag(tmp_path):
    """A stiff end stop (1e8 N/m on 43 kg: omega dt = 7 at a 5 ms step) the explicit
    predictor-corrector cannot hold: the state grows without bound within 0.1 s."""
    stop = {'stiffness': 1.0e8, 'damping': 0.0}
    overrides = {f'elements.suspension_{side}.{key}': value for side in ('left', 'right')
                 for key, value in (('end_stop', stop), ('stroke_limits', [-0.002, 0.002]))}
    scenario = write_scenario(tmp_path, 'diverging', duration=3.0, internal_dt=0.005,
                              control_rate=200.0, vessel_overrides=overrides)
    out = os.path.join(tmp_path, 'run')
    env = ros_env(next_domain_id(), log_dir=tmp_path)
    cmd = [sys.executable, '-m', 'sealab_ros.cli', 'run', scenario, '--out', out]
    process = subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = process.communicate(timeout=RUN_TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 3, output[-4000:]       # the plant's EXIT_DIVERGED
    assert 'Traceback' not in output, output[-4000:]
    # Reported with the offending state: time and every dof's value.
    line = next(line for line in output.splitlines() if 'simulation diverged at t =' in line)
    assert "'platform.heave':" in line and "'pontoon_left.heave':" in line, line
    assert 'vessel_plant exited unexpectedly with code 3' in output
    bag = open_bag(os.path.join(out, 'run.mcap'))        # closed: refused if truncated
    assert bag.complete and bag.topics['/plant/platform/odom'].count > 0
    for topic, key, values in numeric_columns(bag):
        assert np.all(np.isfinite(values)), f'{topic} {key} has non-finite values'
    # The plant's last report, on /diagnostics, is the error with the state.
    plant = last_statuses(bag)['vessel_plant']
    assert plant[0] == 2 and 'simulation diverged at t =' in plant[1], plant[:2]


# -- the launcher's policy for a node that dies --------------------------------------------------

def test_launcher_respawns_a_dying_node_but_not_a_refused_one(tmp_path):
    flag = tmp_path / 'died_once'
    dies_once = f'if [ -e {flag} ]; then sleep 30; else touch {flag}; kill -9 $$; fi'
    nodes = [('flaky', 'sh', [], {'arguments': ['-c', dies_once], 'respawn': True}),
             ('timer', 'sleep', [], {'arguments': ['3'], 'finishes': True})]
    run = start_launcher(nodes, ros_env(log_dir=tmp_path), respawn_delay=0.2)
    try:
        code = run.wait(30.0)
    finally:
        run.cleanup()
    text = run.text()
    assert code == 0, text
    assert 'flaky exited with signal SIGKILL: starting it again in 0.2 s' in text
    assert text.count('started flaky') == 2
    # A refused start (exit 2) would be refused again: it ends the run instead.
    nodes = [('refused', 'sh', [], {'arguments': ['-c', 'exit 2'], 'respawn': True}),
             ('timer', 'sleep', [], {'arguments': ['20'], 'finishes': True})]
    run = start_launcher(nodes, ros_env(log_dir=tmp_path))
    try:
        code = run.wait(30.0)
    finally:
        run.cleanup()
    assert code == 2, run.text()
    assert run.text().count('started refused') == 1


def test_launcher_stops_a_stop_last_node_after_the_others(tmp_path):
    log = tmp_path / 'order'
    trap = f'trap "echo {{name}} >> {log}; exit 0" INT; while true; do sleep 0.05; done'
    nodes = [('recorder', 'sh', [], {'arguments': ['-c', trap.format(name='recorder')],
                                     'stop_last': True}),
             ('worker', 'sh', [], {'arguments': ['-c', 'sleep 0.5; ' + trap.format(
                 name='worker')]}),
             ('timer', 'sleep', [], {'arguments': ['2'], 'finishes': True})]
    run = start_launcher(nodes, ros_env(log_dir=tmp_path))
    try:
        code = run.wait(30.0)
    finally:
        run.cleanup()
    assert code == 0, run.text()
    assert log.read_text().split() == ['worker', 'recorder']
