"""package.xml's dependency keys against the checked list in test/data/rosdep_keys.yaml, and the installed code's
imports against package.xml.

Catches: a key that rosdep cannot resolve or that is end-of-life (``tf2_ros`` for the Python module,
``python3-pytorch-pip``) because every key must be in the list with its source; a third-party module the installed
code imports without a key that provides it (``rosbags`` for stgnit-replay); a test-only package declared as a run-time
dependency (scikit-learn); the launch file without ``ros2launch``.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
KEYS = yaml.safe_load((REPO / "test" / "data" / "rosdep_keys.yaml").read_text())
DEPEND_TAGS = ("depend", "build_depend", "build_export_depend", "exec_depend", "test_depend", "buildtool_depend")


def declared() -> dict[str, set[str]]:
    """``{tag: keys}`` of package.xml."""
    root = ET.parse(REPO / "package.xml").getroot()
    return {tag: {(e.text or "").strip() for e in root.iter(tag)} for tag in DEPEND_TAGS}


def _optional(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    """Is ``node`` inside a ``try`` whose handlers catch ImportError (an optional import)?"""
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.Try):
            for handler in node.handlers:
                names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
                if any(getattr(n, "id", "") in ("ImportError", "ModuleNotFoundError") for n in names):
                    return True
    return False


def third_party_imports() -> dict[str, str]:
    """``{top-level module: first file}`` imported unconditionally by the installed package (stgnit_ros/)."""
    found: dict[str, str] = {}
    for path in sorted((REPO / "stgnit_ros").rglob("*.py")):
        tree = ast.parse(path.read_text())
        parents = {child: parent for parent in ast.walk(tree) for child in ast.iter_child_nodes(parent)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top.startswith("stgnit_") or _optional(node, parents):
                    continue
                found.setdefault(top, str(path.relative_to(REPO)))
    return found


def test_every_key_is_in_the_checked_list_under_its_tag() -> None:
    keys = declared()
    assert keys["exec_depend"] == set(KEYS["exec_depend"]), keys["exec_depend"] ^ set(KEYS["exec_depend"])
    assert keys["test_depend"] == set(KEYS["test_depend"]), keys["test_depend"] ^ set(KEYS["test_depend"])
    every = set().union(*keys.values())
    assert not every & set(KEYS["refused"]), every & set(KEYS["refused"])
    assert all(KEYS["exec_depend"].values()) and all(KEYS["test_depend"].values())  # each with its source


def test_the_reviewed_keys() -> None:
    """The keys a Jazzy install needs for what ships: the Python tf2, the launch command, torch's system key."""
    keys = declared()
    assert {"tf2_ros_py", "ros2launch", "launch", "launch_ros", "python3-onnxruntime-pip", "python3-rosbags-pip"} <= keys["exec_depend"]
    assert "python3-sklearn" in keys["test_depend"] and "python3-sklearn" not in keys["exec_depend"]


def test_every_module_the_package_imports_has_a_declared_key() -> None:
    keys = declared()
    runtime = keys["exec_depend"] | keys["depend"]
    for module, where in third_party_imports().items():
        if module in KEYS["none"]:
            continue
        assert module in KEYS["modules"], f"{module} (imported in {where}) has no key in test/data/rosdep_keys.yaml"
        assert KEYS["modules"][module] in runtime, f"{module} (imported in {where}) needs {KEYS['modules'][module]} in package.xml"


def test_the_import_scan_sees_unconditional_and_optional_imports() -> None:
    """The scan itself: rosbags (bags/read.py, bags/write.py) is found; tf2_ros, imported in a try/except ImportError, is optional."""
    found = third_party_imports()
    assert "rosbags" in found and "torch" in found and "rclpy" in found
    assert "tf2_ros" not in found
