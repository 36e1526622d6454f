"""The whole graph as separate processes over DDS: `sealab run` end to end.

Each test has its own ROS_DOMAIN_ID and localhost-only discovery (ros_env); every run is bounded
by a timeout and its process group is ended in a finally.
"""
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ros_test_utils import (REPO_ROOT, RunningProcess, next_domain_id, ros_env,
                            stop_process_group)
from sealab_ros.bag.reader import open_bag
from sealab_ros.core.scenario import load_scenario, scenario_path
from sealab_ros.core.vessel_file import vessel_path
from test_faults import last_statuses

pytestmark = pytest.mark.ros
RUN_TIMEOUT = 120.0


def scenario_file(tmp_path, name='graph', **changes):
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    raw.update({'duration': 2.0, 'ramp_time': 0.5}, **changes)
    path = os.path.join(tmp_path, f'{name}.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


def sealab_run(scenario, out, env, *extra):
    """Run `sealab run` as a subprocess in its own session; kill the group on timeout."""
    cmd = [sys.executable, '-m', 'sealab_ros.cli', 'run', scenario, '--out', out, *extra]
    process = subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = process.communicate(timeout=RUN_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, 9)
        output, _ = process.communicate()
        pytest.fail(f'sealab run did not finish in {RUN_TIMEOUT} s:\n{output[-4000:]}')
    finally:
        if process.poll() is None:
            os.killpg(process.pid, 9)
    return process.returncode, output


def truth(bag_path, topic):
    cols = open_bag(bag_path).columns(topic)
    return cols


@pytest.fixture
def env():
    return ros_env(next_domain_id())


def test_lockstep_graph_runs_records_and_responds_to_the_sea(tmp_path, env):
    scenario = scenario_file(tmp_path)
    code, output = sealab_run(scenario, os.path.join(tmp_path, 'run'), env)
    assert code == 0, output[-4000:]
    bag = os.path.join(tmp_path, 'run', 'run.mcap')
    cols = truth(bag, '/plant/platform/accel')
    periods = int(round(2.0 / 0.005))
    # Truth at the 100 Hz output rate for the whole run, every period answered in lockstep.
    assert len(cols['stamp']) == periods // 2
    assert np.std(cols['accel.linear.z']) > 1e-3          # the plant responds to the sea
    commands = open_bag(bag).columns('/damper/command')
    stamps = np.asarray(commands['stamp'])
    # One command per period, exactly once. After the plant's last period the clock stands at
    # the end and the controller may go stale and send its fallback, stamped with the end time,
    # before the launcher stops it: a race that is legitimate, so that stamp is not counted.
    in_run = stamps[stamps < 2.0 - 1e-9]
    assert len(in_run) == periods
    assert np.array_equal(np.unique(in_run), in_run)
    assert np.all(stamps <= 2.0 + 1e-9)
    # Nothing any node published is missing from the bag, the first messages included: the
    # plant starts only once the recorder has subscribed to every node's topics.
    summary = open_bag(bag)
    for topic in ('/imu/platform_imu', '/imu/pontoon_left_imu', '/imu/pontoon_right_imu',
                  '/plant/imu_truth/platform_imu', '/sensors/stroke', '/estimate/odom',
                  '/estimate/suspension'):
        assert len(summary.columns(topic)['stamp']) == periods, topic
    assert 'timeouts' not in output or "'timeouts': 0" in output
    assert 'RMS cabin vertical acceleration' in output


def test_damper_command_changes_suspension_force(tmp_path, env):
    forces = {}
    for damping in (40.0, 600.0):
        scenario = scenario_file(tmp_path, f'c{int(damping)}',
                                 sea={'type': 'impact', 'case': 'large_heave',
                                      'amplitude': 0.1, 'frequency': 0.8},
                                 control={'law': 'passive', 'c': damping})
        out = os.path.join(tmp_path, f'c{int(damping)}')
        code, output = sealab_run(scenario, out, env)
        assert code == 0, output[-4000:]
        bag = os.path.join(out, 'run.mcap')
        commands = open_bag(bag).columns('/damper/command')
        # Apart from the controller's passive fallback before its first estimate, every
        # command is the law's value.
        assert np.mean(np.isclose(commands['effort'], damping)) > 0.95
        sus = truth(bag, '/plant/suspension')
        forces[damping] = np.asarray(sus['effort'])[:, 0]
    dynamic = {c: f - f.mean() for c, f in forces.items()}
    assert np.std(dynamic[600.0] - dynamic[40.0]) > 0.05 * np.std(dynamic[40.0])


def test_bad_parameter_stops_node_with_message(env):
    cmd = [sys.executable, '-m', 'sealab_ros.nodes.vessel_plant', '--ros-args',
           '-p', 'scenario:=default', '-p', 'real_time_factor:=-3.0']
    result = subprocess.run(cmd, env=env, cwd=REPO_ROOT, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert 'real_time_factor' in result.stderr and '-3.0' in result.stderr
    assert 'Traceback' not in result.stderr
    cmd[-1] = 'scenario:=no_such_scenario'
    result = subprocess.run(cmd[:-2] + ['-p', 'scenario:=no_such_scenario'], env=env,
                            cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'no_such_scenario' in result.stderr


def test_two_namespaced_graphs_run_side_by_side_without_crosstalk(tmp_path, env):
    """Two graphs in their own namespaces on one domain, at once: each bag holds its own
    graph's topics, and lockstep is deterministic: graph a is bit-identical to a solo run of
    its scenario (the same seed, alone on the machine), graph b (another seed) differs."""
    scenario = scenario_file(tmp_path)
    other = scenario_file(tmp_path, 'other', seed=9)
    procs = []
    for name, path in (('a', scenario), ('b', other)):
        cmd = [sys.executable, '-m', 'sealab_ros.cli', 'run', path, '--out',
               os.path.join(tmp_path, name), '--namespace', name]
        procs.append(subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True,
                                      start_new_session=True))
    outputs = []
    try:
        for process in procs:
            outputs.append(process.communicate(timeout=RUN_TIMEOUT * 2)[0])
    finally:
        for process in procs:
            if process.poll() is None:
                os.killpg(process.pid, 9)
    for process, output in zip(procs, outputs):
        assert process.returncode == 0, output[-4000:]
    # Each bag holds its own graph: the recorder keeps the topics its graph's nodes publish.
    for mine, other in (('a', 'b'), ('b', 'a')):
        recorded = open_bag(os.path.join(tmp_path, mine, 'run.mcap')).topics
        assert f'/{mine}/plant/platform/odom' in recorded
        assert not [t for t in recorded if t.startswith(f'/{other}/')], sorted(recorded)
    # Namespace a's truth equals a solo run of the same scenario: nothing from b got in.
    code, output = sealab_run(scenario, os.path.join(tmp_path, 'solo'), env)
    assert code == 0, output[-4000:]
    side = truth(os.path.join(tmp_path, 'a', 'run.mcap'), '/a/plant/platform/odom')
    solo = truth(os.path.join(tmp_path, 'solo', 'run.mcap'), '/plant/platform/odom')
    sc = load_scenario(scenario)
    samples = int(round(sc.duration * sc.output_rate))
    for key in ('pose.pose.position.z', 'twist.twist.linear.z', 'pose.pose.orientation.x'):
        assert len(solo[key]) == samples, key
        assert np.array_equal(side[key], solo[key]), key
    seed_9 = truth(os.path.join(tmp_path, 'b', 'run.mcap'), '/b/plant/platform/odom')
    assert not np.array_equal(side['pose.pose.position.z'], seed_9['pose.pose.position.z'])


def test_a_graph_does_not_start_in_a_namespace_another_graph_uses(tmp_path, env):
    """Two graphs on one ROS domain and namespace would mix their seas, clocks and commands:
    the second plant sees a second wave_generator on its wave/block before t = 0 and ends the
    run (exit non-zero, saying what to do) instead of recording a mixed run."""
    scenario = scenario_file(tmp_path)
    squatter = RunningProcess(
        [sys.executable, '-m', 'sealab_ros.nodes.wave_generator', '--ros-args', '-p',
         f'scenario:={scenario}', '-p', 'time_mode:=lockstep'], env=env, cwd=REPO_ROOT)
    try:
        assert squatter.wait_for_output('waiting for a subscriber', timeout=60.0), \
            squatter.text()
        code, output = sealab_run(scenario, os.path.join(tmp_path, 'second'), env)
    finally:
        stop_process_group(squatter.process)
    assert code != 0, output[-4000:]
    assert 'another graph runs in namespace /' in output, output[-4000:]
    assert '/waves/block (2 wave_generator publishers)' in output, output[-4000:]
    assert '--namespace' in output


def test_four_imus_at_1khz_are_all_recorded(tmp_path, env):
    """Load: a fourth IMU mount (a vessel file with one more mount) and 1 kHz control, so the
    four IMU nodes each publish 1000 messages a simulated second; lockstep loses none."""
    with open(vessel_path('rescue_catamaran')) as handle:
        vessel = yaml.safe_load(handle)
    vessel['sensor_mounts']['platform_aft_imu'] = {'body': 'platform', 'at': [-0.6, 0.0, 0.55]}
    vessel_file = os.path.join(tmp_path, 'four_imus.yaml')
    with open(vessel_file, 'w') as handle:
        yaml.safe_dump(vessel, handle)
    mounts = ['platform_imu', 'pontoon_left_imu', 'pontoon_right_imu', 'platform_aft_imu']
    duration = 0.5
    scenario = scenario_file(tmp_path, 'four', vessel=vessel_file, duration=duration,
                             ramp_time=0.2, control_rate=1000.0, imus=mounts)
    code, output = sealab_run(scenario, os.path.join(tmp_path, 'run'), env)
    assert code == 0, output[-4000:]
    assert "'timeouts': 0" in output, output[-4000:]
    bag = open_bag(os.path.join(tmp_path, 'run', 'run.mcap'))
    periods = int(round(duration * 1000.0))
    for mount in mounts:
        for topic in (f'/plant/imu_truth/{mount}', f'/imu/{mount}'):
            stamps = bag.columns(topic)['stamp']
            assert len(stamps) == periods, topic
            assert np.allclose(np.diff(stamps), 1e-3), topic


def test_semi_active_law_in_the_graph_matches_the_core_closed_loop(tmp_path, env):
    """The whole control loop over DDS (IMUs, state estimator, skyhook controller, the plant's
    damper lag) against the same law closed loop in the core (sealab simulate): the graph's
    sprung velocity is the cabin odometry with lever arms, the core's the exact attachment
    rows, so the two agree closely but not bit for bit. 8 s of fridsma_skyhook."""
    import json
    from sealab_ros.cli import main
    with open(scenario_path('fridsma_skyhook')) as handle:
        raw = yaml.safe_load(handle)
    raw['duration'] = 8.0
    path = os.path.join(tmp_path, 'skyhook.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    code, output = sealab_run(path, os.path.join(tmp_path, 'graph'), env)
    assert code == 0, output[-4000:]
    bag = os.path.join(tmp_path, 'graph', 'run.mcap')
    efforts = np.asarray(open_bag(bag).columns('/damper/command')['effort'])
    assert efforts.min() < 5.0 and efforts.max() > 55.0     # the law switches over its range
    assert main(['simulate', path, '--out', os.path.join(tmp_path, 'core')]) == 0
    with open(os.path.join(tmp_path, 'core', 'summary.json')) as handle:
        core = json.load(handle)['rms_vertical_accel_g']
    cols = truth(bag, '/plant/cabin/accel')
    t, a = np.asarray(cols['stamp']), np.asarray(cols['accel.linear.z'])
    keep = t >= raw['ramp_time']
    graph = float(np.sqrt(np.mean((a[keep] - a[keep].mean()) ** 2))) / 9.80665
    print(f'\nskyhook, 8 s: RMS cabin vertical acceleration graph {graph:.4f} g, core '
          f'{core:.4f} g')
    assert graph == pytest.approx(core, rel=0.05)


def test_sea_hook_on_the_ukf_in_the_graph_matches_the_core_closed_loop(tmp_path, env):
    """The jumping three-wing craft's loop over DDS: three IMUs, the UKF (filter:=auto), the
    sea-hook controller and the plant's lift-off contacts, against the same law closed loop in
    the core, on the same first 10 s of sealab_sea_hook's sea (`--duration` cuts it in both).
    Measured: graph 0.6461 g, core 0.6365 g (1.5 %; the UKF in the graph starts on the
    first stamp the plant publishes, the core's on t = 0)."""
    import json
    from sealab_ros.cli import main
    code, output = sealab_run('sealab_sea_hook', os.path.join(tmp_path, 'graph'), env,
                              '--duration', '10')
    assert code == 0, output[-4000:]
    bag = os.path.join(tmp_path, 'graph', 'run.mcap')
    efforts = np.asarray(open_bag(bag).columns('/damper/command')['effort'])
    assert efforts.min() < 1100.0 and efforts.max() > 19000.0  # over the 1-20 kN s/m range
    # Every stamp estimated, none answered by the controller's stale fallback (its one stale
    # command comes after the plant's last period). CI read 0.5711 g against 0.6365 g when
    # the plant's t = 0 did not wait for the estimator: the estimator came up late, the
    # fallback answered the first stamps and the UKF started later (0.6578 g with it held
    # back 6 s here, 4 fallbacks); t = 0 now waits for the plant's loop_readers.
    periods = int(round(10.0 / 0.005))
    estimates = np.asarray(open_bag(bag).columns('/estimate/odom')['stamp'])
    assert np.array_equal(np.round(estimates / 0.005), np.arange(periods)), output[-4000:]
    # CI of a091a21 had one inside the run after a 512 ms stall of the loop (the fallback's
    # 0.5 s then): lockstep graphs now run the controller at a 3 s stale timeout.
    counters = {node: values for node, (_, _, values) in last_statuses(open_bag(bag)).items()}
    assert int(counters.get('damper_controller', {}).get('stale', 0)) <= 1, output[-4000:]
    assert counters.get('vessel_plant', {}).get('timeouts') == '0', output[-4000:]
    assert main(['simulate', 'sealab_sea_hook', '--duration', '10',
                 '--out', os.path.join(tmp_path, 'core')]) == 0
    with open(os.path.join(tmp_path, 'core', 'summary.json')) as handle:
        core = json.load(handle)['rms_vertical_accel_g']
    cols = truth(bag, '/plant/hull/accel')
    t, a = np.asarray(cols['stamp']), np.asarray(cols['accel.linear.z'])
    with open(scenario_path('sealab_sea_hook')) as handle:
        ramp = yaml.safe_load(handle)['ramp_time']
    keep = t >= ramp
    graph = float(np.sqrt(np.mean((a[keep] - a[keep].mean()) ** 2))) / 9.80665
    print(f'\nsea-hook on the UKF, 10 s: RMS hull vertical acceleration graph {graph:.4f} g, '
          f'core {core:.4f} g')
    # CI read 0.6407 g (d6834ce) and 0.6442 g (a66db67) where runs here read 0.5360 g: the
    # estimator took the newest damper command on arrival, so a step used the command of the
    # stamp before or not by scheduling (docs/estimator.md item 7). It now takes the damping
    # the plant reports with each stroke reading, by stamp.
    assert graph == pytest.approx(core, rel=0.10)
