"""ament_python package promp_predictor.

The ROS executables ``node`` and ``assist`` (the robot node) go to ``lib/promp_predictor``, where
``ros2 run`` finds them and where ``node`` cannot shadow Node.js on the user's PATH. The
``promp-predictor`` command is the offline/online tool.
"""

import sys
from glob import glob

from setuptools import find_packages, setup

package_name = "promp_predictor"

# colcon installs with ``setup.py install`` (``develop`` for --symlink-install) and sends scripts
# to lib/promp_predictor, where ``ros2 run promp_predictor node`` finds ``node``: setup.cfg's
# ``[install] install_scripts`` for install; for develop, ``script_dir`` below, set only where the
# develop command still has that option (setuptools < 80, which colcon-core requires for
# --symlink-install; newer setuptools reject it, even for ``pip install -e .``). pip builds a
# wheel, whose scripts land on the user's PATH: there an executable named ``node`` would shadow
# Node.js (and ``assist`` is as generic a name), so a wheel carries only ``promp-predictor``.
WHEEL_COMMANDS = {"bdist_wheel", "editable_wheel", "dist_info", "egg_info_for_wheel"}
building_wheel = any(arg in WHEEL_COMMANDS for arg in sys.argv[1:])
console_scripts = ["promp-predictor = promp_predictor.cli:main"]
if not building_wheel:
    console_scripts += ["node = promp_predictor.ros.node_entry:main",
                        "lifecycle_node = promp_predictor.ros.node_entry:main_managed",
                        "assist = promp_predictor.ros.assist:main"]


def develop_options() -> dict:
    """``script_dir`` for ``setup.py develop`` where the command takes it (setuptools < 80)."""
    from setuptools.command.develop import develop

    if "script-dir=" in {option[0] for option in develop.user_options}:
        return {"develop": {"script_dir": "$base/lib/" + package_name}}
    return {}


# Run-time dependencies of the pure core, as compatible ranges. Both ends are tested: the pins of
# requirements.txt (.ci/setup) and the lower bounds, requirements-oldest.txt (.ci/oldest: Ubuntu
# 24.04's apt numpy 1.26.4 and scipy 1.11.4, which a Jazzy machine has, are kept as they are).
# ROS itself (rclpy and the message packages) comes from the ROS install, or from PyPI with the
# ``ros`` extra. package.xml declares the same for rosdep.
INSTALL_REQUIRES = [
    "numpy>=1.26.4,<3",
    "scipy>=1.11.4,<2",
    "numba>=0.59.0,<1",
    "fastdtw>=0.3.4,<0.4",
    "rosbags>=0.11.9,<0.12",
    "matplotlib>=3.8.4,<4",
    "PyYAML>=6.0.1,<7",
    "ruamel.yaml>=0.17.21,<0.20",
    "tqdm>=4.66.2,<5",
]
ROS_FROM_PYPI = [
    "ros-jazzy-rclpy>=7.1,<8",
    "ros-jazzy-common-interfaces>=5.3,<6",
    "ros-jazzy-rmw-fastrtps-cpp>=8.4,<9",
]

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.*")),
        ("share/" + package_name + "/bags/demo", glob("bags/demo/*")),
    ],
    package_data={package_name: ["data/*.npz"]},
    include_package_data=True,
    install_requires=INSTALL_REQUIRES,
    extras_require={"ros": ROS_FROM_PYPI},
    python_requires=">=3.12",
    zip_safe=True,
    maintainer="promp_predictor developers",
    maintainer_email="dev@promp-predictor.local",
    description="Goal and path prediction of human reaching movements with ProMPs, over ROS 2.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": console_scripts},
    options=develop_options(),
)
