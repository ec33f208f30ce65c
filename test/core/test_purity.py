"""followme_core never imports rclpy, directly or through anything it imports."""
import pathlib
import re
import subprocess
import sys

import followme_core

CORE_DIR = pathlib.Path(followme_core.__file__).parent


def test_no_rclpy_in_core_sources():
    pattern = re.compile(r"^\s*(import|from)\s+(rclpy|rosidl|std_msgs)", re.M)
    offenders = [p for p in CORE_DIR.rglob("*.py") if pattern.search(p.read_text())]
    assert offenders == []


def test_importing_every_core_module_loads_no_rclpy():
    mods = sorted("followme_core." + ".".join(p.relative_to(CORE_DIR).with_suffix("").parts)
                  for p in CORE_DIR.rglob("*.py") if p.name != "__init__.py")
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces', 'std_msgs')]\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(mods) >= 8
