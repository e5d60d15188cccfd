"""ament_python package promp_predictor.

The ROS executable ``node`` goes to ``lib/promp_predictor`` (see setup.cfg), where ``ros2 run``
finds it and where it cannot shadow Node.js on the user's PATH. The ``promp-predictor`` command
is the offline/online tool.
"""

import sys
from glob import glob

from setuptools import find_packages, setup

package_name = "promp_predictor"

# colcon installs with ``setup.py install``/``develop`` and setup.cfg sends scripts to
# lib/promp_predictor, where ``ros2 run promp_predictor node`` finds ``node``. pip builds a wheel,
# whose scripts land on the user's PATH: there an executable named ``node`` would shadow Node.js,
# so a wheel carries only ``promp-predictor``.
WHEEL_COMMANDS = {"bdist_wheel", "editable_wheel", "dist_info", "egg_info_for_wheel"}
building_wheel = any(arg in WHEEL_COMMANDS for arg in sys.argv[1:])
console_scripts = ["promp-predictor = promp_predictor.cli:main"]
if not building_wheel:
    console_scripts.append("node = promp_predictor.node:main")

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/bags/demo", glob("bags/demo/*")),
    ],
    package_data={package_name: ["data/*.npz"]},
    include_package_data=True,
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="promp_predictor developers",
    maintainer_email="dev@promp-predictor.local",
    description="Goal and path prediction of human reaching movements with ProMPs, over ROS 2.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": console_scripts},
)
