"""Launch one prophec search suite: household sim, planner and executor.

    ros2 launch prophec_sim search.launch.py [namespace:=/robot1] [autostart:=false]
        [household_sim_params_file:=FILE] [planner_params_file:=FILE] [executor_params_file:=FILE]
        [secure:=true keystore:=DIR]

The nodes are the ones ``prophec_sim.processes.node_specs.SUITE_NODES`` lists (the demo and tests start
the same list); each gets its shipped parameter file from ``share/<package>/config`` unless the
matching ``<node>_params_file`` argument names another (the files are keyed ``/**`` so they apply
under any namespace). ``autostart:=false`` leaves the (lifecycle) nodes unconfigured for a lifecycle
manager. ``secure:=true`` turns on every node's message security (signed envelopes, enclaves
``/prophec/<node>`` of ``keystore``, made by ``prophec_security create-suite DIR``; '' =
``$ROS_SECURITY_KEYSTORE``); the client then needs ``prophec_search --secure``. Start a search with ``ros2 run prophec_sim prophec_search --target milk --namespace /robot1``.
"""

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from prophec_sim.processes.node_specs import SUITE_NODES

NAMESPACE_ARGUMENT = "namespace"
AUTOSTART_ARGUMENT = "autostart"  # the nodes' parameter of the same name (prophec_msgs_py.ros.managed_node)
#: The nodes' message-security parameters of the same names (prophec_msgs_py.security.node_security).
SECURE_ARGUMENT = "secure"
KEYSTORE_ARGUMENT = "keystore"


def params_file_argument(node_name: str) -> str:
    """Name of the launch argument holding ``node_name``'s parameter file."""
    return f"{node_name}_params_file"


def generate_launch_description() -> LaunchDescription:
    actions = [DeclareLaunchArgument(NAMESPACE_ARGUMENT, default_value="",
                                     description="namespace of the whole suite, e.g. /robot1 ('' = root)"),
               DeclareLaunchArgument(AUTOSTART_ARGUMENT, default_value="true",
                                     description="configure and activate every node at start"),
               DeclareLaunchArgument(SECURE_ARGUMENT, default_value="false",
                                     description="sign every prophec message and accept only verified ones"),
               DeclareLaunchArgument(KEYSTORE_ARGUMENT, default_value="",
                                     description="keystore folder for secure:=true ('' = $ROS_SECURITY_KEYSTORE)")]
    for spec in SUITE_NODES:
        default = f"{get_package_share_directory(spec.package)}/config/{spec.params_file}"
        actions.append(DeclareLaunchArgument(params_file_argument(spec.node_name), default_value=default,
                                             description=f"parameter file of the {spec.node_name} node"))
    for spec in SUITE_NODES:
        actions.append(Node(
            package=spec.package, executable=spec.executable, name=spec.node_name,
            namespace=LaunchConfiguration(NAMESPACE_ARGUMENT),
            parameters=[LaunchConfiguration(params_file_argument(spec.node_name)),
                        {AUTOSTART_ARGUMENT: LaunchConfiguration(AUTOSTART_ARGUMENT),
                         SECURE_ARGUMENT: LaunchConfiguration(SECURE_ARGUMENT),
                         KEYSTORE_ARGUMENT: LaunchConfiguration(KEYSTORE_ARGUMENT)}],
            output="screen",
        ))
    return LaunchDescription(actions)
