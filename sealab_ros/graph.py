"""The whole node graph of one scenario as processes: what ``sealab run`` starts.

``graph_nodes`` turns a scenario into launcher NodeSpecs: wave_generator, vessel_plant (ends
the run), one imu_sensor per mount, state_estimator, damper_controller and, if recording,
bag_recorder. Everything goes under the scenario's (or the given) namespace; the clock topic
is remapped into it too, so two graphs in simulated time run side by side without crosstalk.
With ``respawn`` the nodes that rebuild their state from their inputs (IMUs, estimator,
controller) are started again when they die, instead of ending the run.
The same graph is in launch/sealab_graph.launch.py for ROS 2 installs.

A scenario with a ``displacement`` section adds a displacement_estimator on those mounts. A
scenario with driven dofs and a ``measured_in`` section (paper 002, 3.2.3) also starts its truth
scenario's graph under ``measured_in.namespace`` (one control period longer, its plant not
ending the run) with an estimator on the truth's pontoon IMUs whose output is remapped onto this
graph's ``plant/drive``: measured pontoon motion in, platform motion out.
"""
import dataclasses
import math
import os

from sealab_ros.core.errors import InputError
from sealab_ros.core.scenario import (estimator_settings, load_scenario, measured_in_truth_path,
                                      scenario_path)
from sealab_ros.launcher import NodeSpec
from sealab_ros.nodes import topics
from sealab_ros.nodes.bag_recorder import READER_NODE as RECORDER_READER_NODE

#: sim/real: how long the estimator holds a stamp for a missing input. The IMU path has one
#: node more than the stroke path, and under load (2 shared cores) it arrives tens of ms later:
#: with the estimator's default of 2 periods most stamps went predict-only and their late inputs
#: were refused out of order. Lockstep needs no margin (the plant waits for each command).
REAL_TIME_INPUT_SKEW = 0.05  # s

NODE_MODULES = {
    'wave_generator': 'sealab_ros.nodes.wave_generator',
    'vessel_plant': 'sealab_ros.nodes.vessel_plant',
    'imu_sensor': 'sealab_ros.nodes.imu_sensor',
    'state_estimator': 'sealab_ros.nodes.state_estimator',
    'damper_controller': 'sealab_ros.nodes.damper_controller',
    'bag_recorder': 'sealab_ros.nodes.bag_recorder',
    'displacement_estimator': 'sealab_ros.nodes.displacement_estimator',
}
TRUTH_PREFIX = 'truth_'   # launcher names of the measured-in truth graph's nodes
MEASURED_IN_DRIVE_TIMEOUT = 300.0   # wall s: the truth graph must simulate a window first
#: Lockstep's wall-clock timeouts (s): the controller's stale fallback and the plant's hold of
#: the previous command. Simulated time stands still while they run, so they only have to
#: tell a dead peer from a stalled one: the nodes' defaults (0.5 and 2 s) are for sim and
#: real time. CI of a091a21 saw a 512 ms sensor-to-command stall on a loaded machine; the
#: fallback then answered a stamp of the sea-hook graph in the middle of the run.
LOCKSTEP_STALE_TIMEOUT = 3.0
LOCKSTEP_COMMAND_TIMEOUT = 6.0


def normalise_namespace(namespace):
    namespace = (namespace or '').strip('/')
    return f'/{namespace}' if namespace else ''


def graph_nodes(scenario_name, *, namespace=None, time_mode=None, duration=None, bag=None,
                extra_params=None, respawn=False, displacement=None, displacement_topic=None):
    """NodeSpecs for the scenario's graph. ``bag``: MCAP path to record to, or None.

    ``displacement`` ({'mounts', 'names'}) replaces the scenario's section of that name and
    ``displacement_topic`` is where the estimator's output goes (default estimate/displacement).
    """
    path = os.path.abspath(scenario_path(scenario_name))
    scenario = load_scenario(path)
    model = scenario.model()
    ns = normalise_namespace(scenario.namespace if namespace is None else namespace)
    mode = time_mode or scenario.time_mode
    sim = mode in ('sim', 'lockstep')
    extra = dict(extra_params or {})

    def args(node, params=None, clock_user=True, scenario_param=True):
        out = ['-p', f'scenario:={path}'] if scenario_param else []
        if ns:
            out += ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock']
        if clock_user:
            out += ['-p', f'use_sim_time:={"true" if sim else "false"}']
        for key, value in {**(params or {}), **extra.get(node, {})}.items():
            out += ['-p', f'{key}:={value}']
        return out

    # The plant's start waits for exactly the IMU nodes this graph launches.
    plant_params = {'time_mode': mode,
                    'loop_imus': _yaml_list(scenario.imus or model.mount_names)}
    controller_params = {}
    if mode == 'lockstep':
        plant_params['command_timeout'] = LOCKSTEP_COMMAND_TIMEOUT
        controller_params['stale_timeout'] = LOCKSTEP_STALE_TIMEOUT
    if duration and float(duration) > scenario.duration + 1e-9:
        # The wave generator's sea record is the scenario's length: beyond it the plant would
        # wait wave_timeout for every period.
        raise InputError(path, 'duration', float(duration),
                         f"must be at most the scenario's duration {scenario.duration:g} s "
                         '(its sea record is that long): lengthen the scenario instead')
    if duration:
        plant_params['duration'] = float(duration)
    truth_specs = []
    if scenario.measured_in:
        truth_specs = _measured_in_truth(scenario, model, path, ns, mode, duration, bool(bag))
        # The first drive sample comes a window after the truth's start (15.5 s simulated).
        plant_params['drive_timeout'] = MEASURED_IN_DRIVE_TIMEOUT
    if bag:
        plant_params['wait_for_subscribers'] = 'true'
        # t = 0 waits until the recorder subscribes to what the other nodes publish as well,
        # or their first messages would come before its discovery picked them up.
        plant_params['recorder_node'] = RECORDER_READER_NODE
        plant_params['recorded_topics'] = _yaml_list(
            _published_by_others(scenario, model, displacement, displacement_topic))
    est = estimator_settings(scenario, model)
    section = displacement if displacement is not None else scenario.displacement
    plant_params['loop_readers'] = _yaml_list(_loop_readers(scenario, model, est, extra,
                                                            section))
    specs = [
        NodeSpec('wave_generator', NODE_MODULES['wave_generator'],
                 args('wave_generator', {'time_mode': mode})),
        NodeSpec('vessel_plant', NODE_MODULES['vessel_plant'],
                 args('vessel_plant', plant_params, clock_user=False), finishes=True),
    ]
    for mount in (scenario.imus or model.mount_names):
        name = f'imu_{mount}'
        specs.append(NodeSpec(name, NODE_MODULES['imu_sensor'],
                              args(name, {'mount': mount}) + ['-r', f'__node:={name}'],
                              respawn=respawn))
    if est['cabin_imu'] and est['unsprung_imu']:
        est_params = {}
        if mode != 'lockstep':
            period = scenario.control_every * scenario.internal_dt
            est_params['max_wait_periods'] = math.ceil(REAL_TIME_INPUT_SKEW / period - 1e-9)
        # Named in the arguments, as the plant's loop_readers name them: ros2 launch names a
        # node after its spec (truth_state_estimator in a truth graph) where none is given.
        specs.append(NodeSpec('state_estimator', NODE_MODULES['state_estimator'],
                              args('state_estimator', est_params) + node_name('state_estimator'),
                              respawn=respawn))
    specs.append(NodeSpec('damper_controller', NODE_MODULES['damper_controller'],
                          args('damper_controller', controller_params)
                          + node_name('damper_controller'),
                          respawn=respawn))
    if section:
        missing = [m for m in section['mounts'] if m not in (scenario.imus or model.mount_names)]
        if missing:
            raise InputError(path, 'displacement.mounts', missing,
                             'must be IMUs of the graph (the scenario\'s imus)')
        remap = ['-r', f'estimate/displacement:={displacement_topic}'] if displacement_topic \
            else []
        specs.append(NodeSpec('displacement_estimator', NODE_MODULES['displacement_estimator'],
                              args('displacement_estimator', {
                                  'mounts': _yaml_list(section['mounts']),
                                  'names': _yaml_list(section.get('names', section['mounts']))})
                              + remap + node_name('displacement_estimator')))
    specs += truth_specs
    # The bag holds this graph's topics (and its truth graph's), not another graph's on the
    # same ROS domain.
    graph_namespaces = [ns or '/'] + ([f'{ns}/{scenario.measured_in["namespace"]}']
                                      if scenario.measured_in else [])
    if bag:
        specs.append(NodeSpec('bag_recorder', NODE_MODULES['bag_recorder'],
                              # Wall-clock timers: its discovery must run before t = 0.
                              args('bag_recorder', {'output': os.path.abspath(bag),
                                                    'scenario_file': path,
                                                    'publish_time': 'header',
                                                    # the run's own, --time-mode included
                                                    'time_mode': mode,
                                                    'publisher_namespaces': _yaml_list(
                                                        graph_namespaces)},
                                   clock_user=False, scenario_param=False),
                              stop_last=True))
    return scenario, model, specs


def _published_by_others(scenario, model, displacement, displacement_topic):
    """Topics the graph's nodes other than the plant publish (relative names)."""
    published = [topics.WAVE_BLOCK, topics.WAVE_PROBES, topics.DAMPER_COMMAND]
    published += [topics.imu_measured(m) for m in (scenario.imus or model.mount_names)]
    est = estimator_settings(scenario, model)
    if est['cabin_imu'] and est['unsprung_imu']:
        published += [topics.ESTIMATE_ODOM, topics.ESTIMATE_SUSPENSION]
    if (displacement if displacement is not None else scenario.displacement):
        published.append(displacement_topic or topics.DISPLACEMENT)
    return published


def node_name(name):
    """The ROS arguments that give a node its name."""
    return ['-r', f'__node:={name}']


def _loop_readers(scenario, model, est, extra, displacement_section):
    """'node:topic' for what the plant's t = 0 waits on beyond the IMU nodes and the
    controller's publisher: every input subscription of the estimator, the controller and the
    displacement estimator (node names as the nodes name themselves, = their spec names)."""
    # The IMU nodes read the plant's truth: the plant's writer must have matched each (the
    # recorder's match alone let t = 0 go before one IMU node could read it).
    imus = scenario.imus or model.mount_names
    readers = [f'imu_{m}:{topics.imu_truth(m)}' for m in imus]
    if est['cabin_imu'] and est['unsprung_imu']:
        options = {**est, **extra.get('state_estimator', {})}
        if options['filter'] == 'heave':
            mounts = [options['cabin_imu'], options['unsprung_imu']]
        else:
            mounts = [m for m in imus if m in model.mounts]
        readers += [f'state_estimator:{topics.imu_measured(m)}' for m in mounts]
        readers.append(f'state_estimator:{topics.STROKE_SENSORS}')
    if extra.get('damper_controller', {}).get('source', 'estimate') == 'estimate':
        inputs = [topics.ESTIMATE_ODOM, topics.ESTIMATE_SUSPENSION]
    else:
        inputs = [topics.body_odom(model.spec.cabin), topics.SUSPENSION]
    readers += [f'damper_controller:{topic}' for topic in inputs]
    if displacement_section:
        readers += [f'displacement_estimator:{topics.imu_measured(m)}'
                    for m in displacement_section['mounts']]
    return readers


def _yaml_list(items):
    return '[' + ', '.join(f"'{item}'" for item in items) + ']'


def _measured_in_truth(scenario, model, path, ns, mode, duration, recording):
    """The truth graph whose pontoon IMUs drive this scenario's driven dofs."""
    from sealab_ros.core.measured_in import mount_on
    driven = [label.split(':', 1)[1] for label in model.input_labels[model.n_probes:]]
    if not driven or not all(label.endswith('.heave') for label in driven):
        raise InputError(path, 'measured_in', scenario.measured_in,
                         f'needs a vessel with driven heave dofs (vessel {model.name} has '
                         f'inputs {model.input_labels[model.n_probes:] or "none"})')
    truth_name = measured_in_truth_path(path, scenario.measured_in['scenario'])
    truth = load_scenario(truth_name)
    if truth.measured_in:
        raise InputError(path, 'measured_in.scenario', truth_name,
                         'must name a scenario without a measured_in section of its own')
    truth_model = truth.model()
    bodies = [label.rsplit('.', 1)[0] for label in driven]
    mounts = [mount_on(truth_model, body, truth.imus) for body in bodies]
    truth_ns = f'{ns}/{scenario.measured_in["namespace"]}'
    period = scenario.control_every * scenario.internal_dt
    # One period more than this plant: its last period needs the sample at its end.
    run = float(duration or scenario.duration) + period
    if run > truth.duration + 1e-9:
        raise InputError(path, 'duration', run - period,
                         f'must be at most the truth scenario {truth.name}\'s duration '
                         f'{truth.duration:g} s less one control period ({period:g} s): the '
                         'truth plant runs that period more, inside its sea record')
    _, _, specs = graph_nodes(
        truth_name, namespace=truth_ns, time_mode=mode, duration=run,
        # Recorded: the truth plant also waits for the recorder, so its bag starts at t = 0.
        extra_params={'displacement_estimator': {'duration': run}, 'vessel_plant': (
            {'wait_for_subscribers': 'true'} if recording else {})},
        displacement={'mounts': mounts, 'names': driven},
        displacement_topic=f'{ns}/plant/drive')
    out = []
    for spec in specs:
        changes = {'name': TRUTH_PREFIX + spec.name}
        if spec.name == 'vessel_plant':
            changes.update(finishes=False, required=False)   # this graph's plant ends the run
        out.append(dataclasses.replace(spec, **changes))
    return out


_DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')
#: Fast DDS profile of localhost_only_env: UDP on 127.0.0.1, no shared memory, and the
#: reliable writers' 100 ms heartbeat of WRITER_TIMES_PROFILE.
LOCALHOST_UDP_PROFILE = os.path.join(_DATA, 'fastdds_localhost_udp.xml')
#: Fast DDS profile of graph_env otherwise: only the reliable writers' 100 ms heartbeat (Fast
#: DDS's 3 s would stall a lockstep loop 3 s on each datagram lost at its end).
WRITER_TIMES_PROFILE = os.path.join(_DATA, 'fastdds_writer_times.xml')


def graph_env(base=None):
    """Environment for the children: UDP transport by default (shared memory can discover
    peers and carry no data in containers) with WRITER_TIMES_PROFILE, the caller's choices
    kept (a profile of their own is theirs whole). A caller that asks for
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (and names no static peers) gets it through
    :func:`localhost_only_env`, the same isolation without shared memory."""
    env = dict(os.environ if base is None else base)
    own_profile = any(env.get(name) for name in (
        'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'))
    if (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
            and not env.get('ROS_STATIC_PEERS') and not own_profile):
        env = localhost_only_env(env)
    elif not own_profile:   # this profile names no transports: the switch picks them
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = WRITER_TIMES_PROFILE
        env.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def graph_env_changes(base=None):
    """``(set, unset)``: the variables :func:`graph_env` gives a value ``base`` (default
    os.environ) does not have, and those it drops: what a launcher of its own (ros2 launch,
    a shell before ros2 run) must apply to give its nodes the graph's settings."""
    base = dict(os.environ if base is None else base)
    env = graph_env(base)
    return ({k: v for k, v in env.items() if base.get(k) != v},
            [k for k in base if k not in env])


def localhost_only_env(base=None):
    """``base`` (default os.environ) with DDS discovery and data on this machine only: UDP on
    127.0.0.1 through LOCALHOST_UDP_PROFILE, under the SUBNET range, with which rmw_fastrtps
    leaves a profile's transports and locators alone.

    Why not ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: with it, Jazzy's rmw_fastrtps always
    adds Fast DDS's shared-memory transport (FASTDDS_BUILTIN_TRANSPORTS and a profile's
    transports are then not used: each node had a shared-memory port and its threads). A
    shared-memory port whose reader was SIGKILLed can hold up the writers still sending to it:
    Fast DDS checks such a port's health for up to 1 s (healthy_check_timeout_ms) when it opens
    or regenerates it, in the writer's own thread under a synchronous publish. The plant was seen
    blocked over 1 s in a publish to the reader just killed (test_faults; not reproduced at
    will), and every such kill leaves its segments in /dev/shm. Over UDP a dead reader costs a
    writer a datagram nobody reads. Nodes with this profile and nodes on the LOCALHOST or SUBNET
    range of the same domain find each other (checked both ways)."""
    env = dict(os.environ if base is None else base)
    for name in ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS', 'FASTDDS_BUILTIN_TRANSPORTS',
                 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env.pop(name, None)   # the first is deprecated; the others would fight the profile
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = LOCALHOST_UDP_PROFILE
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return env
