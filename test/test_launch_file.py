"""launch/sealab_graph.launch.py builds the same nodes as `sealab run` (launch is stubbed:
there is no `launch` package on a pip-only machine; the real one is on ROS 2 installs)."""
import importlib.util
import sys
import types

from ros_test_utils import REPO_ROOT
from sealab_ros.graph import WRITER_TIMES_PROFILE, graph_nodes


def load_launch_module(monkeypatch):
    recorded = []

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs
            recorded.append(self)

    stubs = {
        'launch': {'LaunchDescription': Action},
        'launch.actions': {name: Action for name in (
            'DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler')},
        'launch.event_handlers': {'OnProcessExit': Action},
        'launch.events': {'Shutdown': Action},
        'launch.substitutions': {'LaunchConfiguration': Action},
        'launch_ros.actions': {'Node': Action},
        'launch_ros': {},
    }
    for name, attrs in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(
        'sealab_graph_launch', REPO_ROOT / 'launch' / 'sealab_graph.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, recorded


def test_launch_file_turns_the_graph_into_nodes(monkeypatch):
    module, _ = load_launch_module(monkeypatch)
    _, _, specs = graph_nodes('default', namespace='boat1', bag='/tmp/x.mcap')
    for spec in specs:
        params, remaps, name, namespace = module._split_ros_args(spec.ros_args)
        assert namespace == '/boat1'
        assert ('/clock', '/boat1/clock') in remaps
        if spec.name.startswith('imu_'):
            assert name == spec.name and params['mount'] == spec.name[4:]
        if spec.name in ('vessel_plant', 'bag_recorder'):
            assert 'use_sim_time' not in params      # the clock source and the recorder
        else:
            assert params['use_sim_time'] is True
            assert params['scenario'].endswith('default.yaml')
    description = module.generate_launch_description()
    assert description is not None


def test_launch_file_respawns_with_keep_going_and_gives_the_recorder_time(monkeypatch):
    module, _ = load_launch_module(monkeypatch)
    values = {'scenario': 'default', 'namespace': '', 'time_mode': '', 'record': 'true',
              'bag': '/tmp/x.mcap', 'keep_going': 'true'}

    class Configuration:                  # what the launch arguments resolve to
        def __init__(self, key):
            self.key = key

        def perform(self, context):
            return values[self.key]

    monkeypatch.setattr(module, 'LaunchConfiguration', Configuration)
    nodes = {a.kwargs['name']: a.kwargs for a in module._graph(None) if 'executable' in a.kwargs}
    _, _, specs = graph_nodes('default', bag='/tmp/x.mcap', respawn=True)
    for spec in specs:
        kwargs = nodes[spec.name]
        assert kwargs.get('respawn', False) is spec.respawn, spec.name
        assert ('sigterm_timeout' in kwargs) is spec.stop_last, spec.name
    assert nodes['state_estimator']['respawn'] and nodes['bag_recorder']['sigterm_timeout']
    values['keep_going'] = 'false'
    nodes = {a.kwargs['name']: a.kwargs for a in module._graph(None) if 'executable' in a.kwargs}
    assert not any(kwargs.get('respawn') for kwargs in nodes.values())


def test_launch_file_gives_the_nodes_the_dds_settings_of_sealab_run(monkeypatch):
    """UDP and the reliable writers' 100 ms heartbeat (graph_env), unless the caller's
    environment holds a profile of its own."""
    module, _ = load_launch_module(monkeypatch)
    monkeypatch.setattr(module, 'LaunchConfiguration', lambda key: types.SimpleNamespace(
        perform=lambda context: {'scenario': 'default', 'record': 'false', 'keep_going': 'false'}
        .get(key, '')))
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        monkeypatch.delenv(name, raising=False)

    def node_envs():
        return [a.kwargs['additional_env'] for a in module._graph(None)
                if 'executable' in a.kwargs]
    envs = node_envs()
    assert len(envs) > 5
    for env in envs:
        assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == WRITER_TIMES_PROFILE
        assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/etc/own.xml')
    for env in node_envs():
        assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env   # the caller's, inherited


def test_the_plant_waits_for_every_loop_reader_by_the_name_each_node_runs_under(monkeypatch):
    """The plant's t = 0 waits until the estimator reads every IMU and the stroke sensors and
    the controller reads the estimate; each node named in loop_readers runs under that name
    in both launchers (sealab run and ros2 launch)."""
    from sealab_ros.nodes import damper_controller, state_estimator
    module, _ = load_launch_module(monkeypatch)
    _, _, specs = graph_nodes('sealab_sea_hook', bag='/tmp/x.mcap')
    by_name = {spec.name: spec for spec in specs}
    params, _, _, _ = module._split_ros_args(by_name['vessel_plant'].ros_args)
    readers = params['loop_readers']      # the launch file parses the YAML list
    assert readers == [
        'imu_hull_imu:plant/imu_truth/hull_imu',
        'imu_skid_front_imu:plant/imu_truth/skid_front_imu',
        'imu_skid_rear_imu:plant/imu_truth/skid_rear_imu',
        'state_estimator:imu/hull_imu', 'state_estimator:imu/skid_front_imu',
        'state_estimator:imu/skid_rear_imu', 'state_estimator:sensors/stroke',
        'damper_controller:estimate/odom', 'damper_controller:estimate/suspension']
    for node in {reader.split(':')[0] for reader in readers}:
        _, _, name, _ = module._split_ros_args(by_name[node].ros_args)
        assert name == node
    assert state_estimator.NODE_NAME == 'state_estimator'
    assert damper_controller.NODE_NAME == 'damper_controller'
    # Lockstep's wall-clock timeouts only tell a dead peer from a stalled one: seconds, not
    # the sim/real defaults (a 512 ms stall had the fallback answer a stamp mid-run).
    controller, _, _, _ = module._split_ros_args(by_name['damper_controller'].ros_args)
    assert float(controller['stale_timeout']) == 3.0 and float(params['command_timeout']) == 6.0
    _, _, sim_specs = graph_nodes('sealab_sea_hook', time_mode='sim')
    for spec in sim_specs:
        sim_params, _, _, _ = module._split_ros_args(spec.ros_args)
        assert 'stale_timeout' not in sim_params and 'command_timeout' not in sim_params
    # A controller on the truth reads the cabin's odometry and the suspension truth instead.
    _, _, specs = graph_nodes('default', extra_params={'damper_controller': {'source': 'truth'}})
    params, _, _, _ = module._split_ros_args(specs[1].ros_args)
    readers = params['loop_readers']      # the launch file parses the YAML list
    assert readers[-2:] == ['damper_controller:plant/platform/odom',
                            'damper_controller:plant/suspension']
    assert readers[3:-2] == ['state_estimator:imu/platform_imu',
                             'state_estimator:imu/pontoon_left_imu',
                             'state_estimator:imu/pontoon_right_imu',
                             'state_estimator:sensors/stroke']
