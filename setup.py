"""ament_python package stgnit_ros (also installable with pip into a virtual environment)."""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "stgnit_ros"


def _requirements(name: str) -> list[str]:
    """The pinned requirements of ``name`` beside this file (none when it is not there, e.g. in an sdist)."""
    path = Path(__file__).resolve().parent / name
    lines = path.read_text().splitlines() if path.is_file() else []
    return [line.split("#")[0].strip() for line in lines if line.split("#")[0].strip()]


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={"stgnit_ros.weights": ["*.pt", "*.json", "*.jsonl", "*.onnx"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/train", glob("config/train/*.yaml")),  # config/train.yaml extends these
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
    ],
    # The trained weights are package data (stgnit_ros/weights/*.pt, found by stgnit_ros.weights.default_model_path):
    # a colcon install has them under lib/python3.*/site-packages/stgnit_ros/weights, a pip install likewise.
    install_requires=["setuptools"],
    # The node's pip dependencies are requirements.txt; training, evaluation, export and tests add these
    # (`pip install '.[train]'`, the same pins as requirements-train.txt).
    extras_require={"train": _requirements("requirements-train.txt")},
    zip_safe=False,
    maintainer="stgnit_ros developers",
    maintainer_email="dev@stgnit-ros.invalid",
    description="STGN-IT pedestrian trajectory prediction node for ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "stgnit-train = stgnit_ros.tools.train:main",
            "stgnit-eval = stgnit_ros.tools.evaluate:main",
            "stgnit-replay = stgnit_ros.tools.replay:main",
            "stgnit-convert = stgnit_ros.bags.convert:main",
            "stgnit-bench = stgnit_ros.tools.bench:main",
            "stgnit-scenarios = stgnit_ros.tools.scenarios:main",
            "stgnit-export = stgnit_ros.tools.export:main",
            "predictor = stgnit_ros.ros.node:main",
        ],
    },
)
