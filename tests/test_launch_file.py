"""``launch/search.launch.py`` starts exactly what ``prophec_sim.processes.group`` starts.

The ROS launch packages are not installable here, so the file's ``generate_launch_description`` runs
against minimal stand-in ``launch`` / ``launch_ros`` / ``ament_index_python`` modules that only record
what they are given. The records are compared with ``node_specs.SUITE_NODES`` as the suite uses it
(``ProcessGroup.start_suite``, observed without starting processes) and with the console scripts
``ros2 run`` resolves (``setup.py`` entry points).
"""

from __future__ import annotations

import importlib.util
import re
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from prophec_sim.processes import node_specs
from prophec_sim.processes.group import SRC_ROOT, ProcessGroup

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / "src/prophec_sim/prophec_sim/launch/search.launch.py"
#: Where the stand-in ament index says a package's share folder is.
FAKE_SHARE = "/opt/fake_install/share"


class Record:
    """A stand-in launch action or substitution: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Record):
    def __eq__(self, other: object) -> bool:
        return isinstance(other, LaunchConfiguration) and self.args == other.args

    def __hash__(self) -> int:
        return hash(self.args)


def stand_in_modules() -> dict[str, types.ModuleType]:
    def module(name: str, **attrs: Any) -> types.ModuleType:
        made = types.ModuleType(name)
        for key, value in attrs.items():
            setattr(made, key, value)
        return made

    launch_actions = type("DeclareLaunchArgument", (Record,), {})
    description = type("LaunchDescription", (Record,), {})
    node = type("Node", (Record,), {})
    return {
        "launch": module("launch", LaunchDescription=description),
        "launch.actions": module("launch.actions", DeclareLaunchArgument=launch_actions),
        "launch.substitutions": module("launch.substitutions", LaunchConfiguration=LaunchConfiguration),
        "launch_ros": module("launch_ros"),
        "launch_ros.actions": module("launch_ros.actions", Node=node),
        "ament_index_python": module("ament_index_python"),
        "ament_index_python.packages": module(
            "ament_index_python.packages", get_package_share_directory=lambda package: f"{FAKE_SHARE}/{package}"),
    }


def load_description(monkeypatch: pytest.MonkeyPatch) -> Any:
    for name, module in stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("search_launch", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    launch_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_module)
    return launch_module.generate_launch_description()


def console_scripts(package: str) -> dict[str, str]:
    """``executable -> module`` from the package's setup.py entry points (what ``ros2 run`` finds)."""
    text = (ROOT / "src" / package / "setup.py").read_text(encoding="utf-8")
    return dict(re.findall(r'"(\w+) = ([\w.]+):main"', text))


def test_launch_file_starts_the_suites_executables_with_its_parameter_files(monkeypatch: pytest.MonkeyPatch) -> None:
    description = load_description(monkeypatch)
    (actions,) = description.args
    arguments = {a.args[0]: a.kwargs["default_value"] for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    assert arguments["namespace"] == ""
    from prophec_msgs_py.ros.managed_node import AUTOSTART_DEFAULT

    assert arguments["autostart"] == str(AUTOSTART_DEFAULT).lower()  # the nodes' default: the suite passes none
    from prophec_msgs_py.security.node_security import SecurityConfig

    assert arguments["secure"] == str(SecurityConfig.secure).lower()  # message security off unless asked for
    assert arguments["keystore"] == SecurityConfig.keystore

    started: list[tuple[str, Path | None, str]] = []

    def record_start(self: ProcessGroup, module: str, name: str, **kwargs: Any) -> None:
        started.append((module, kwargs.get("params_file"), kwargs.get("namespace")))

    monkeypatch.setattr(ProcessGroup, "start", record_start)
    ProcessGroup(Path("/nonexistent")).start_suite(namespace="/robot1")

    assert len(nodes) == len(started) == len(node_specs.SUITE_NODES)
    for node, (module, params_file, namespace), spec in zip(nodes, started, node_specs.SUITE_NODES):
        kwargs = node.kwargs
        assert (kwargs["package"], kwargs["executable"], kwargs["name"]) == (spec.package, spec.executable,
                                                                               spec.node_name)
        assert console_scripts(spec.package)[spec.executable] == module == spec.module
        parameters, overrides = kwargs["parameters"]
        assert overrides == {name: LaunchConfiguration(name) for name in ("autostart", "secure", "keystore")}
        shipped = arguments[parameters.args[0]]
        assert shipped == f"{FAKE_SHARE}/{spec.package}/config/{spec.params_file}"
        assert params_file == SRC_ROOT / spec.package / "config" / spec.params_file and params_file.is_file()
        assert kwargs["namespace"] == LaunchConfiguration("namespace") and namespace == "/robot1"
