"""ament_python build script for followme_nodes."""
from setuptools import find_packages, setup

PACKAGE = "followme_nodes"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["data/*", "data/**/*", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=['mcap', 'mcap-ros2-support', 'pymavlink', 'tqdm'],
    zip_safe=True,
    maintainer="FollowMe developers",
    maintainer_email="followme@example.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "followme = followme_nodes.cli:main",
        "master = followme_nodes.master_node:main",
        "slave = followme_nodes.slave_node:main",
        "slave_group = followme_nodes.slave_group:main",
        "recorder = followme_nodes.recorder_node:main",
        "bridge = followme_nodes.mavlink.bridge_node:main",
    ]},
)
