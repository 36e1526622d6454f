"""Start the whole sealab_ros graph of one scenario on a ROS 2 install (ros2 launch).

    ros2 launch sealab_ros sealab_graph.launch.py scenario:=default namespace:=boat1 \\
        time_mode:=lockstep record:=true bag:=runs/boat1.mcap keep_going:=false

The node list, parameters and remappings come from sealab_ros.graph.graph_nodes, the same
function `sealab run` uses on pip-only machines, so both start the same graph.
``keep_going:=true`` respawns the IMUs, the estimator and the controller after a crash (as
``sealab run --keep-going``). launch stops every process at once on shutdown, so the
recorder's "stopped last" of ``sealab run`` becomes a longer SIGINT-to-SIGTERM grace here: it
drains what is queued and closes the bag on SIGINT. The nodes get the DDS settings that
`sealab run` gives its own (graph_env: UDP and the reliable writers' 100 ms heartbeat), where
the caller's environment does not already hold them.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sealab_ros.graph import graph_env_changes, graph_nodes
from sealab_ros.launcher import RESPAWN_DELAY

STOP_LAST_GRACE = 15.0   # s a stop_last node (the recorder) gets between SIGINT and SIGTERM


def _split_ros_args(ros_args):
    """(parameters dict, remappings list, node name) from '-p k:=v' / '-r a:=b' pairs."""
    params, remaps, name, namespace = {}, [], None, None
    it = iter(ros_args)
    for flag in it:
        value = next(it)
        key, _, rhs = value.partition(':=')
        if flag == '-p':
            params[key] = yaml_value(rhs)
        elif key == '__node':
            name = rhs
        elif key == '__ns':
            namespace = rhs
        else:
            remaps.append((key, rhs))
    return params, remaps, name, namespace


def yaml_value(text):
    import yaml
    return yaml.safe_load(text)


def _graph(context):
    get = lambda key: LaunchConfiguration(key).perform(context)  # noqa: E731
    bag = get('bag') if get('record').lower() == 'true' else None
    _, _, specs = graph_nodes(get('scenario'), namespace=get('namespace') or None,
                              time_mode=get('time_mode') or None, bag=bag,
                              respawn=get('keep_going').lower() == 'true')
    env, _ = graph_env_changes()   # (what it drops, launch cannot)
    actions = []
    for spec in specs:
        params, remaps, name, namespace = _split_ros_args(spec.ros_args)
        executable = spec.target.rsplit('.', 1)[-1]
        extra = {'respawn': True, 'respawn_delay': RESPAWN_DELAY} if spec.respawn else {}
        if spec.stop_last:
            extra['sigterm_timeout'] = str(STOP_LAST_GRACE)
        node = Node(package='sealab_ros', executable=executable, name=name or spec.name,
                    namespace=namespace or '', parameters=[params], remappings=remaps,
                    additional_env=env, output='screen', **extra)
        actions.append(node)
        if spec.finishes:
            # The plant ends the run: shut the whole launch down when it exits.
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=[EmitEvent(event=Shutdown(reason='run ended'))])))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='default'),
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('time_mode', default_value=''),
        DeclareLaunchArgument('record', default_value='true'),
        DeclareLaunchArgument('bag', default_value='run.mcap'),
        DeclareLaunchArgument('keep_going', default_value='false'),
        OpaqueFunction(function=_graph),
    ])
