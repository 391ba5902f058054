"""Every package.xml declares what its package uses, by rosdep key (issue #17).

On a real Jazzy apt install ``rosdep install --from-paths src`` is the only thing that installs a
package's dependencies, so each one must be named in package.xml: what the package's modules
import (exec_depend or depend), what its tests import (test_depend, or already exec_depend), the
node packages and the launch machinery of its launch files, the ``ros2`` verbs of its scripts,
and for the interface package the packages of its field types. Plain pytest: no ROS graph.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest
import yaml
from catkin_pkg.package import InvalidPackage, parse_package

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

# rosdep key of each third-party top-level module: rosdistro's rosdep/python.yaml names for
# Python libraries, the package name for ROS packages (jazzy/distribution.yaml).
ROSDEP_KEYS = {
    # ROS packages
    "action_msgs": "action_msgs",
    "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces",
    "diagnostic_msgs": "diagnostic_msgs",
    "geometry_msgs": "geometry_msgs",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "nav_msgs": "nav_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "rclpy": "rclpy",
    "rosgraph_msgs": "rosgraph_msgs",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    "std_srvs": "std_srvs",
    "unique_identifier_msgs": "unique_identifier_msgs",
    # Python libraries with an apt package behind the key
    "catkin_pkg": "python3-catkin-pkg",
    "hypothesis": "python3-hypothesis",
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "numpy": "python3-numpy",
    "psutil": "python3-psutil",
    "ruamel": "python3-ruamel.yaml",
    "pytest": "python3-pytest",
    "scipy": "python3-scipy",
    "setuptools": "python3-setuptools",
    "yaml": "python3-yaml",
    # Python libraries whose rosdep key installs them with pip (no apt package on noble)
    "control": "python-control-pip",
    "rosbags": "python3-rosbags-pip",
}

# Libraries with no rosdep key at all (none in rosdistro's rosdep/*.yaml): module -> pip
# distribution. rosdep cannot install them; package.xml names them in a comment containing
# "no rosdep key" so a user installs them by hand (requirements/ pins them for this workspace).
NO_ROSDEP_KEY = {
    "distributed": "distributed",
    "foxglove": "foxglove-sdk",
    "pygad": "pygad",
    "ruckig": "ruckig",
}

# What a package's launch files need besides their node packages: the launch core, the YAML
# front end, the Node action and the `ros2 launch` verb.
LAUNCH_YAML_KEYS = ("launch", "launch_yaml", "launch_ros", "ros2launch")
# rosidl's requirements of an interface package (rosidl_generate_interfaces' documentation).
INTERFACE_BUILDTOOL = "rosidl_default_generators"
INTERFACE_RUNTIME = "rosidl_default_runtime"
INTERFACE_GROUP = "rosidl_interface_packages"
INTERFACE_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}  # fmt: skip
# A ROS type name in a string constant ("sensor_msgs/msg/JointState"): the recorder and the
# report import such types by name (importlib), so their packages are dependencies too.
TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]*)/(msg|srv|action)/[A-Z][A-Za-z0-9]*$")
# Calls that import the module named by their first argument.
IMPORTING_CALLS = {"import_module", "importorskip", "__import__"}


def project_packages(src: Path = SRC) -> set[str]:
    return {p.parent.name for p in src.glob("*/package.xml")}


def _used(found: dict[str, tuple[Path, int]], name: str, path: Path, line: int) -> None:
    found.setdefault(name, (path, line))


def imported_modules(path: Path) -> dict[str, tuple[Path, int]]:
    """Top-level modules ``path`` imports (at any depth, function-local ones too), and ROS type
    packages it names in string constants, each with where it is first used."""
    tree = ast.parse(path.read_text(), str(path))
    found: dict[str, tuple[Path, int]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                _used(found, alias.name.split(".")[0], path, node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            _used(found, node.module.split(".")[0], path, node.lineno)
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            arg = node.args[0]
            if name in IMPORTING_CALLS and isinstance(arg, ast.Constant):
                if isinstance(arg.value, str) and arg.value and not arg.value.startswith("."):
                    _used(found, arg.value.split(".")[0], path, node.lineno)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = TYPE_NAME.match(node.value)
            if match:
                _used(found, match.group(1), path, node.lineno)
    return found


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _key_of(module: str, project: set[str]) -> str | None:
    if module in project:
        return module
    return ROSDEP_KEYS.get(module)


def _no_key_comments(xml_text: str) -> str:
    comments = re.findall(r"<!--(.*?)-->", xml_text, flags=re.S)
    return "\n".join(c for c in comments if "no rosdep key" in c.lower())


def launch_requirements(launch_file: Path) -> set[str]:
    """Packages a YAML launch file needs: its nodes' pkg (a ``$(var x)`` resolved to the arg's
    default), every ``$(find-pkg-share x)`` and ``$(find-pkg-prefix x)``, and the launch
    machinery."""
    text = launch_file.read_text()
    entries = (yaml.safe_load(text) or {}).get("launch", [])
    defaults = {e["arg"]["name"]: str(e["arg"].get("default", "")) for e in entries if "arg" in e}
    needed = set(LAUNCH_YAML_KEYS)
    for entry in entries:
        if "node" in entry:
            pkg = str(entry["node"]["pkg"])
            pkg = re.sub(r"\$\(var (\w+)\)", lambda m: defaults.get(m.group(1), ""), pkg)
            needed.add(pkg)
    needed |= set(re.findall(r"\$\(find-pkg-(?:share|prefix) (\w+)\)", text))
    return needed


def script_requirements(script: Path) -> set[str]:
    """The ros2 verbs (``ros2 run`` -> ros2run) and the literal packages of ``ros2 run`` in a
    shell script's command lines."""
    needed = set()
    for line in script.read_text().splitlines():
        command = line.split("#", 1)[0]
        for verb, rest in re.findall(r"(?:^|[;&|(]\s*|\s)ros2 (\w+)(.*)", command):
            needed.add(f"ros2{verb}")
            pkg = re.match(r"\s+([a-z][a-z0-9_]*)\s", rest + " ")
            if verb == "run" and pkg:
                needed.add(pkg.group(1))
    return needed


def interface_type_packages(pkg_dir: Path) -> dict[str, Path]:
    """Packages of the field types of an interface package's .msg/.srv/.action files."""
    found: dict[str, Path] = {}
    for path in sorted(pkg_dir.glob("*/*")):
        if path.suffix not in (".msg", ".srv", ".action"):
            continue
        if path.suffix == ".action":
            found.setdefault("action_msgs", path)
        for line in path.read_text().splitlines():
            fields = line.split("#", 1)[0].split()
            if not fields or fields[0] == "---":
                continue
            base = re.sub(r"\[.*\]$", "", fields[0]).split("<=")[0]
            if base == "Header":  # rosidl's alias of std_msgs/Header
                found.setdefault("std_msgs", path)
            elif "/" in base:
                found.setdefault(base.split("/")[0], path)
            elif base not in INTERFACE_PRIMITIVES and not base[:1].isupper():
                raise AssertionError(f"{path}: field type '{base}' is not a known primitive")
    return found


def check_package(pkg_dir: Path, project: set[str], root: Path = ROOT) -> list[str]:
    """Every dependency problem of one package, one line each naming file, module, package.xml."""
    xml = pkg_dir / "package.xml"
    xml_name = _rel(xml, root)
    try:
        warnings: list[str] = []
        package = parse_package(str(xml), warnings=warnings)  # validates; raises if invalid
        package.validate()
    except InvalidPackage as error:
        return [f"{xml_name}: does not validate: {error}"]
    problems = [f"{xml_name}: {w}" for w in warnings]
    if package.package_format != 3:
        problems.append(f"{xml_name}: format is {package.package_format}, the rule is format 3")
    exec_deps = {d.name for d in package.exec_depends}  # <depend> counts here too
    test_deps = {d.name for d in package.test_depends}
    build_deps = {d.name for d in package.build_depends}
    no_key_text = _no_key_comments(xml.read_text())
    known = set(ROSDEP_KEYS.values()) | set(LAUNCH_YAML_KEYS) | project
    known |= {"ros2run", "ros2service", "ros2topic", "ros2param", "ros2bag"}

    def need(key: str, where: str, what: str, tags: set[str], tag_name: str) -> None:
        if key == package.name or key in tags:
            return
        declared = " (declared, but only as test_depend)" if key in test_deps else ""
        problems.append(
            f"{where}: {what} needs <{tag_name}>{key}</{tag_name}> in {xml_name}{declared}"
        )

    if package.get_build_type() == "ament_python":
        needed_exec: set[str] = set()
        needed_test: set[str] = set()
        # setup.py is colcon's build step, not the package's code (build tools as declared).
        code = [p for p in pkg_dir.rglob("*.py") if p.relative_to(pkg_dir).parts[0] != "test"]
        code = [p for p in code if p.name != "setup.py"]
        tests = sorted((pkg_dir / "test").rglob("*.py"))
        for files, needed, tags, tag_name in (
            (sorted(code), needed_exec, exec_deps, "exec_depend"),
            (tests, needed_test, exec_deps | test_deps, "test_depend"),
        ):
            first_use: dict[str, tuple[Path, int]] = {}
            for path in files:
                for module, use in imported_modules(path).items():
                    first_use.setdefault(module, use)
            for module, (where, line) in sorted(first_use.items()):
                if module in sys.stdlib_module_names:
                    continue
                loc = f"{_rel(where, root)}:{line}"
                if module in NO_ROSDEP_KEY:
                    pip = NO_ROSDEP_KEY[module]
                    if not re.search(rf"\b{re.escape(pip)}\b", no_key_text):
                        problems.append(
                            f"{loc}: imports '{module}', which has no rosdep key: {xml_name}"
                            f" must name pip '{pip}' in a comment saying 'no rosdep key'"
                        )
                    continue
                key = _key_of(module, project)
                if key is None:
                    problems.append(
                        f"{loc}: imports '{module}', unknown to test_package_deps.ROSDEP_KEYS:"
                        f" add its rosdep key there and declare it in {xml_name}"
                    )
                    continue
                needed.add(key)
                need(key, loc, f"imports '{module}'", tags, tag_name)
        for launch_file in sorted((pkg_dir / "launch").glob("*.yaml")):
            for key in sorted(launch_requirements(launch_file)):
                needed_exec.add(key)
                loc = _rel(launch_file, root)
                need(key, loc, f"the launch file uses '{key}'", exec_deps, "exec_depend")
        for script in sorted((pkg_dir / "scripts").glob("*.sh")):
            for key in sorted(script_requirements(script)):
                needed_exec.add(key)
                loc = _rel(script, root)
                need(key, loc, f"the script uses '{key}'", exec_deps, "exec_depend")
        # Stale or misspelt keys: rosdep fails on an unknown key, and a stale one installs
        # what nothing uses.
        for key in sorted(exec_deps - needed_exec):
            why = "nothing in the package uses it" if key in known else "not a key this test knows"
            problems.append(f"{xml_name}: <exec_depend>{key}</exec_depend>: {why}")
        for key in sorted(test_deps - needed_test):
            why = "no test uses it" if key in known else "not a key this test knows"
            problems.append(f"{xml_name}: <test_depend>{key}</test_depend>: {why}")
    else:
        for key, where in sorted(interface_type_packages(pkg_dir).items()):
            if key == package.name:
                continue
            if key not in build_deps or key not in exec_deps:
                problems.append(
                    f"{_rel(where, root)}: uses '{key}' types, which need <depend>{key}</depend>"
                    f" in {xml_name}"
                )
        buildtools = {d.name for d in package.buildtool_depends}
        if INTERFACE_BUILDTOOL not in buildtools:
            problems.append(f"{xml_name}: needs <buildtool_depend>{INTERFACE_BUILDTOOL}")
        if INTERFACE_RUNTIME not in exec_deps:
            problems.append(f"{xml_name}: needs <exec_depend>{INTERFACE_RUNTIME}")
        if INTERFACE_GROUP not in {g.name for g in package.member_of_groups}:
            problems.append(f"{xml_name}: needs <member_of_group>{INTERFACE_GROUP}")
    return problems


PACKAGE_DIRS = sorted(p.parent for p in SRC.glob("*/package.xml"))


@pytest.mark.parametrize("pkg_dir", PACKAGE_DIRS, ids=lambda p: p.name)
def test_package_xml_declares_every_dependency(pkg_dir):
    problems = check_package(pkg_dir, project_packages())
    assert not problems, "\n".join(problems)


def test_every_package_is_checked():
    assert {p.name for p in PACKAGE_DIRS} == {
        "hybrid_mt_bringup",
        "hybrid_mt_control",
        "hybrid_mt_ga",
        "hybrid_mt_msgs",
        "hybrid_mt_sim",
    }


def test_libraries_without_a_rosdep_key_are_pinned_in_requirements():
    pinned = {
        re.split(r"[=<>~\[ ;]", line.strip())[0].lower().replace("_", "-")
        for path in (ROOT / "requirements").glob("*.txt")
        for line in path.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    missing = {pip for pip in NO_ROSDEP_KEY.values() if pip.lower() not in pinned}
    assert not missing, f"requirements/ pins none of {sorted(missing)}"


def test_the_interface_package_depends_on_its_field_type_packages():
    # The field types are read, not assumed: Header -> std_msgs, Vector3 -> geometry_msgs and
    # the action -> action_msgs (rosidl_generate_interfaces fails without that depend).
    assert set(interface_type_packages(SRC / "hybrid_mt_msgs")) == {
        "action_msgs",
        "geometry_msgs",
        "std_msgs",
    }


def test_the_launch_file_needs_its_nodes_and_the_launch_machinery():
    needed = launch_requirements(SRC / "hybrid_mt_bringup" / "launch" / "hybrid_mt.launch.yaml")
    # The driver package is "$(var driver_package)": its default, hybrid_mt_sim, is resolved.
    nodes = {"hybrid_mt_bringup", "hybrid_mt_sim", "hybrid_mt_control", "hybrid_mt_ga"}
    assert nodes | set(LAUNCH_YAML_KEYS) <= needed


# The checker itself, on synthetic packages: each must find what is missing.

MANIFEST = """<?xml version="1.0"?>
<package format="3">
  <name>demo_pkg</name>
  <version>0.1.0</version>
  <description>Synthetic package of the checker's own tests.</description>
  <maintainer email="m@example.invalid">M</maintainer>
  <license>Apache-2.0</license>
{deps}
  <export><build_type>ament_python</build_type></export>
</package>
"""


def _synthetic(tmp_path: Path, deps: str, code: str, test_code: str = "") -> Path:
    pkg = tmp_path / "src" / "demo_pkg"
    (pkg / "demo_pkg").mkdir(parents=True)
    (pkg / "test").mkdir()
    (pkg / "package.xml").write_text(MANIFEST.format(deps=deps))
    (pkg / "setup.py").write_text("from setuptools import setup\n\nsetup()\n")
    (pkg / "demo_pkg" / "__init__.py").write_text("")
    (pkg / "demo_pkg" / "core.py").write_text(code)
    (pkg / "test" / "test_core.py").write_text(test_code)
    return pkg


FUNCTION_LOCAL_NUMPY = "import json\n\n\ndef f():\n    import numpy as np\n    return np, json\n"


def test_checker_finds_a_missing_function_local_import(tmp_path):
    pkg = _synthetic(tmp_path, "  <exec_depend>rclpy</exec_depend>", FUNCTION_LOCAL_NUMPY)
    (pkg / "demo_pkg" / "node.py").write_text("import rclpy\n")
    problems = check_package(pkg, {"demo_pkg"}, root=tmp_path)
    assert problems == [
        "src/demo_pkg/demo_pkg/core.py:5: imports 'numpy' needs"
        " <exec_depend>python3-numpy</exec_depend> in src/demo_pkg/package.xml"
    ]


def test_checker_passes_the_same_package_once_declared(tmp_path):
    pkg = _synthetic(tmp_path, "  <exec_depend>python3-numpy</exec_depend>", FUNCTION_LOCAL_NUMPY)
    assert check_package(pkg, {"demo_pkg"}, root=tmp_path) == []


def test_checker_wants_exec_depend_for_code_and_test_depend_for_tests(tmp_path):
    deps = "  <test_depend>python3-numpy</test_depend>"
    pkg = _synthetic(tmp_path, deps, FUNCTION_LOCAL_NUMPY, "import hypothesis\nimport pytest\n")
    problems = check_package(pkg, {"demo_pkg"}, root=tmp_path)
    assert len(problems) == 4, problems
    assert "core.py:5: imports 'numpy'" in problems[0]
    assert "(declared, but only as test_depend)" in problems[0]
    assert "<test_depend>python3-hypothesis</test_depend>" in problems[1]
    assert "<test_depend>python3-pytest</test_depend>" in problems[2]
    assert problems[3].endswith("<test_depend>python3-numpy</test_depend>: no test uses it")


def test_checker_names_an_unknown_module_and_a_stale_key(tmp_path):
    deps = "  <exec_depend>python3-distributed</exec_depend>"
    pkg = _synthetic(tmp_path, deps, "from frobnicate.sub import thing\n")
    problems = check_package(pkg, {"demo_pkg"}, root=tmp_path)
    assert len(problems) == 2, problems
    assert problems[0].startswith("src/demo_pkg/demo_pkg/core.py:1: imports 'frobnicate'")
    assert "src/demo_pkg/package.xml" in problems[0]
    assert problems[1] == (
        "src/demo_pkg/package.xml: <exec_depend>python3-distributed</exec_depend>:"
        " not a key this test knows"
    )


def test_checker_wants_a_comment_for_a_library_without_a_rosdep_key(tmp_path):
    code = "def f():\n    import pygad\n    return pygad\n"
    pkg = _synthetic(tmp_path, "", code)
    problems = check_package(pkg, {"demo_pkg"}, root=tmp_path)
    assert len(problems) == 1 and "must name pip 'pygad'" in problems[0], problems
    pkg = _synthetic(tmp_path / "b", "  <!-- No rosdep key: pip install pygad -->", code)
    assert check_package(pkg, {"demo_pkg"}, root=tmp_path) == []


def test_checker_reads_type_names_and_launch_nodes(tmp_path):
    code = 'TYPES = ["sensor_msgs/msg/JointState"]\n'
    pkg = _synthetic(tmp_path, "", code)
    (pkg / "launch").mkdir()
    launch = "launch:\n- arg: {name: p, default: other_pkg}\n- node: {pkg: $(var p), exec: x}\n"
    (pkg / "launch" / "a.launch.yaml").write_text(launch)
    problems = "\n".join(check_package(pkg, {"demo_pkg", "other_pkg"}, root=tmp_path))
    for key in ("sensor_msgs", "other_pkg", *LAUNCH_YAML_KEYS):
        assert f"<exec_depend>{key}</exec_depend>" in problems


def test_checker_rejects_a_manifest_that_does_not_validate(tmp_path):
    pkg = _synthetic(tmp_path, "  <exec_depend>rclpy</exec_depend>", "import rclpy\n")
    xml = pkg / "package.xml"
    xml.write_text(xml.read_text().replace("<license>Apache-2.0</license>", ""))
    problems = check_package(pkg, {"demo_pkg"}, root=tmp_path)
    assert len(problems) == 1 and "does not validate" in problems[0], problems
