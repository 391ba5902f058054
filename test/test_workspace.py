"""The workspace itself: the colcon install layout, setup's error messages (the manifests:
test_package_deps.py)."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = [
    "hybrid_mt_msgs",
    "hybrid_mt_control",
    "hybrid_mt_ga",
    "hybrid_mt_sim",
    "hybrid_mt_bringup",
]


@pytest.mark.parametrize("name", PACKAGES)
def test_package_is_installed_in_the_ament_index(name):
    from ament_index_python.packages import get_package_prefix

    prefix = Path(get_package_prefix(name))
    assert prefix == ROOT / "install" / name


def _copy_setup_script(tmp_path: Path) -> Path:
    (tmp_path / "tools").mkdir()
    shutil.copy(ROOT / "tools" / "setup_venv.sh", tmp_path / "tools")
    shutil.copy(ROOT / "tools" / "patch_venv_cmake.py", tmp_path / "tools")
    shutil.copytree(ROOT / "requirements", tmp_path / "requirements")
    return tmp_path / "tools" / "setup_venv.sh"


def test_setup_says_clearly_when_python_311_is_missing(tmp_path):
    script = _copy_setup_script(tmp_path)
    env = dict(os.environ, PYTHON="python3.11-not-installed-here")
    run = subprocess.run(["bash", str(script)], capture_output=True, text=True, env=env)
    assert run.returncode == 1
    assert "Python 3.11 is required" in run.stderr
    assert "Traceback" not in run.stderr + run.stdout


def test_setup_says_clearly_when_the_registry_cannot_be_reached(tmp_path):
    script = _copy_setup_script(tmp_path)
    # Nothing listens on the discard port of loopback: every index request is refused at once.
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    env.update(
        PIP_CONFIG_FILE=os.devnull,
        PIP_INDEX_URL="http://127.0.0.1:9/simple",
        PIP_NO_CACHE_DIR="1",
        PYTHON=shutil.which("python3.11") or "python3.11",
        PATH="/usr/local/bin:/usr/bin:/bin:" + os.environ.get("PATH", ""),
    )
    if shutil.which(env["PYTHON"]) is None:
        pytest.skip("no system python3.11 to create a venv with")
    run = subprocess.run(
        ["bash", str(script)], capture_output=True, text=True, env=env, timeout=300
    )
    assert run.returncode == 1
    assert "Check that the Python package registry is reachable" in run.stderr
    assert "Traceback" not in run.stderr.split("error: installing")[-1]


def test_the_discovery_profile_is_installed_valid_and_in_use():
    import xml.etree.ElementTree as ET

    from ament_index_python.packages import get_package_share_directory

    installed = (
        Path(get_package_share_directory("hybrid_mt_bringup"))
        / "config"
        / "fastdds_single_host.xml"
    )
    root = ET.parse(installed).getroot()
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    participant = root.find("d:profiles/d:participant", ns)
    assert participant is not None and participant.get("is_default_profile") == "true"
    config = participant.find("d:rtps/d:builtin/d:discovery_config", ns)
    assert int(config.find("d:initialAnnouncements/d:count", ns).text) == 10
    assert int(config.find("d:leaseAnnouncement/d:sec", ns).text) == 1
    # tools/env.sh (sourced by make test) points Fast DDS at it, so every node of the tests uses
    # it.
    assert (
        Path(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_bytes() == installed.read_bytes()
    )
