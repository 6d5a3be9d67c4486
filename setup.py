"""ament_python package sdfric_ros (colcon build, or pip install for the sdfric CLI)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "sdfric_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    # rclpy, the messages, numpy, scipy... come from ROS 2 (rosdep keys in package.xml) or from
    # requirements.txt on a machine without ROS; nothing is forced on a full ROS install.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="sdfric_ros maintainers",
    maintainer_email="maintainers@sdfric.invalid",
    description="Sampled P control of a disk with viscous damping and Coulomb friction (ROS 2 Jazzy).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "sdfric = sdfric_ros.cli.main:main",
            "plant = sdfric_ros.ros.entry:plant",
            "controller = sdfric_ros.ros.entry:controller",
            "monitor = sdfric_ros.ros.entry:monitor",
            "replay = sdfric_ros.ros.entry:replay",
            "composed = sdfric_ros.ros.entry:composed",
        ],
    },
)
