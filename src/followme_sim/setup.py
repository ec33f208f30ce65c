"""ament_python build script for followme_sim."""
from setuptools import find_packages, setup

PACKAGE = "followme_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["data/*", "data/**/*", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=['numpy'],
    zip_safe=True,
    maintainer="FollowMe developers",
    maintainer_email="followme@example.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={"console_scripts": ['sim = followme_sim.sim_node:main']},
)
