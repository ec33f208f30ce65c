"""Every package.xml declares what its package imports: the other followme packages, the ROS
message and client packages, and the Python libraries (by their rosdep key); nothing it never imports."""
from __future__ import annotations

import ast
import pathlib
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ["followme_core", "followme_msgs_py", "followme_sim", "followme_nodes"]
# import name -> rosdep key of the Python libraries the packages use
PYTHON_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "pyproj": "python3-pyproj",
               "scipy": "python3-scipy", "mcap": "python3-mcap", "zstandard": "python3-zstandard",
               "lz4": "python3-lz4", "numba": "python3-numba", "tqdm": "python3-tqdm",
               "matplotlib": "python3-matplotlib", "pymavlink": "python3-pymavlink", "geojson": "python3-geojson",
               "fastkml": "python3-fastkml", "pygeoif": "python3-pygeoif", "foxglove": "python3-foxglove-sdk",
               "distributed": "python3-distributed"}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "rosidl_runtime_py", "std_msgs", "std_srvs", "nav_msgs", "sensor_msgs",
                "geometry_msgs", "trajectory_msgs", "rosgraph_msgs", "tf2_msgs"}


def imported_top_levels(pkg: str) -> set[str]:
    out: set[str] = set()
    for path in (ROOT / "src" / pkg / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return out - set(sys.stdlib_module_names) - {"__future__", pkg}


def declared(pkg: str) -> set[str]:
    root = ET.parse(ROOT / "src" / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(pkg):
    imports = imported_top_levels(pkg)
    unknown = imports - set(PYTHON_KEYS) - ROS_PACKAGES - set(PACKAGES)
    assert not unknown, f"{pkg} imports {sorted(unknown)}: give them a rosdep key here"
    needed = {PYTHON_KEYS.get(m, m) for m in imports}
    have = declared(pkg)
    assert needed - have == set(), f"{pkg}/package.xml misses {sorted(needed - have)}"
    assert have - needed == set(), f"{pkg}/package.xml declares {sorted(have - needed)} that {pkg} never imports"
