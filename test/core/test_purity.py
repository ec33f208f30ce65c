"""The layers hold at run time: importing the core loads no ROS, importing the simulator loads no node.

The static contracts (every import statement, see ``.importlinter``) run in ``make lint``; these
tests import every module of a layer in a fresh interpreter and look at what was actually loaded,
which also catches imports by name (``importlib``) that a static graph cannot see.
"""
import pathlib
import subprocess
import sys

import pytest

import followme_core
import followme_msgs_py
import followme_sim

ROS = ("rclpy", "rcl_interfaces", "std_msgs", "nav_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs")


def _modules(package) -> list[str]:
    root = pathlib.Path(package.__file__).parent
    return sorted(f"{package.__name__}." + ".".join(p.relative_to(root).with_suffix("").parts)
                  for p in root.rglob("*.py") if p.name != "__init__.py")


def _loaded_after_import(mods: list[str], forbidden: tuple[str, ...]) -> list[str]:
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {forbidden!r}))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])


def test_importing_every_core_module_loads_no_ros_and_no_other_followme_package():
    mods = _modules(followme_core)
    assert len(mods) >= 9
    assert _loaded_after_import(mods, ROS + ("followme_msgs_py", "followme_sim", "followme_nodes")) == []


@pytest.mark.parametrize("package, above", [(followme_msgs_py, ("followme_sim", "followme_nodes")),
                                            (followme_sim, ("followme_nodes",))])
def test_importing_a_layer_loads_nothing_above_it(package, above):
    mods = _modules(package)
    assert len(mods) >= 10
    assert _loaded_after_import(mods, above) == []
