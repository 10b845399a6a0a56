"""ament_python package stgnit_ros (also installable with pip into a virtual environment)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "stgnit_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={"stgnit_ros.weights": ["*.pt", "*.json", "*.jsonl", "*.onnx"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
    ],
    # The trained weights are package data (stgnit_ros/weights/*.pt, found by stgnit_ros.weights.default_model_path):
    # a colcon install has them under lib/python3.*/site-packages/stgnit_ros/weights, a pip install likewise.
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="stgnit_ros developers",
    maintainer_email="dev@stgnit-ros.invalid",
    description="STGN-IT pedestrian trajectory prediction node for ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "stgnit-train = stgnit_ros.tools.train:main",
            "stgnit-eval = stgnit_ros.tools.evaluate:main",
            "stgnit-replay = stgnit_ros.bags.replay:main",
            "stgnit-convert = stgnit_ros.bags.convert:main",
            "stgnit-bench = stgnit_ros.tools.bench:main",
            "stgnit-scenarios = stgnit_ros.tools.scenarios:main",
            "stgnit-export = stgnit_ros.tools.export:main",
            "predictor = stgnit_ros.ros.node:main",
        ],
    },
)
