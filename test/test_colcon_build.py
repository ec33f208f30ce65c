"""`colcon build` in the repo root builds all four ament_python packages."""
import os
import pathlib
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ["followme_core", "followme_msgs_py", "followme_nodes", "followme_sim"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_is_ament_python_format_3(pkg):
    d = ROOT / "src" / pkg
    root = ET.parse(d / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == pkg
    assert root.find("export/build_type").text == "ament_python"
    assert (d / "resource" / pkg).exists() and (d / "setup.py").exists()
    cfg = (d / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{pkg}" in cfg and f"install_scripts=$base/lib/{pkg}" in cfg


@pytest.mark.slow
def test_colcon_build_builds_all_packages(tmp_path):
    colcon = shutil.which("colcon", path=str(pathlib.Path(sys.executable).parent))
    assert colcon, "colcon is installed in the venv by the Makefile"
    work = tmp_path / "ws"
    shutil.copytree(ROOT / "src", work / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONDONTWRITEBYTECODE="1")
    r = subprocess.run([colcon, "--log-base", str(work / "log"), "build", "--base-paths", "src",
                        "--build-base", "build", "--install-base", "install"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for pkg in PACKAGES:
        assert f"Finished <<< {pkg}" in r.stdout, r.stdout
        share = work / "install" / pkg / "share"
        assert (share / "ament_index" / "resource_index" / "packages" / pkg).exists()
        assert (share / pkg / "package.xml").exists()
    assert (work / "install" / "followme_nodes" / "lib" / "followme_nodes" / "followme").exists()
