"""The package as ROS users get it: colcon build, then the executable found through the ament index.

ros2run resolves ``ros2 run gear_dynamics_ros sim_node`` to
``get_package_prefix("gear_dynamics_ros")/lib/gear_dynamics_ros/sim_node``; this
test builds a workspace with colcon (from PyPI), makes the same lookup with the
workspace on AMENT_PREFIX_PATH, starts what it finds and receives its data.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SKIP_DIRS = {".venv", ".git", "build", "install", "log", "__pycache__", "docs", ".pytest_cache", "recordings"}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "gear_dynamics_ros"
    shutil.copytree(ROOT, src, ignore=lambda d, names: [n for n in names if n in SKIP_DIRS or n.endswith(".egg-info")])
    colcon = Path(sys.executable).with_name("colcon")
    env = dict(os.environ)
    env["PATH"] = f"{colcon.parent}{os.pathsep}{env.get('PATH', '')}"
    r = subprocess.run([str(colcon), "build", "--packages-select", "gear_dynamics_ros"], cwd=ws, env=env,
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    return ws / "install" / "gear_dynamics_ros"


def ament_env(prefix: Path) -> dict[str, str]:
    env = dict(os.environ)
    site = next(prefix.glob("lib/python3*/site-packages"))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", sys.prefix)])
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def test_colcon_installs_the_ament_layout(workspace):
    assert (workspace / "lib" / "gear_dynamics_ros" / "sim_node").is_file()
    share = workspace / "share" / "gear_dynamics_ros"
    assert (share / "package.xml").is_file()
    assert (share / "config" / "paper.yaml").is_file() and (share / "config" / "physical.yaml").is_file()
    assert (share / "launch" / "gear_dynamics.launch.py").is_file()
    index = workspace / "share" / "ament_index" / "resource_index" / "packages" / "gear_dynamics_ros"
    assert index.exists()


def test_ros2run_lookup_starts_the_node_and_data_arrives(workspace, launch, ros_env):
    env = ament_env(workspace)
    env.update({k: v for k, v in ros_env["env"].items() if k.startswith(("ROS_", "FAST"))})
    lookup = subprocess.run(
        [sys.executable, "-c",
         "from ament_index_python.packages import get_package_prefix as p; print(p('gear_dynamics_ros'))"],
        env=env, capture_output=True, text=True, check=True)
    prefix = Path(lookup.stdout.strip())
    assert prefix == workspace
    exe = prefix / "lib" / "gear_dynamics_ros" / "sim_node"
    assert os.access(exe, os.X_OK)
    sim, probe = launch(command=[str(exe)], env=env)
    # a fresh install compiles the numba kernels once (cached afterwards): allow for it; that took 60-110 s on
    # this machine, more than 120 s on a loaded day
    probe.spin_until(lambda: probe.sample_count() > 5000, 480, "5000 samples from the colcon-installed node", sim)
    assert probe.descriptions and probe.descriptions[-1]["columns"][1] == "x_s1p1"
    imported = subprocess.run([sys.executable, "-c", "import gear_dynamics_ros; print(gear_dynamics_ros.__file__)"],
                              env=env, capture_output=True, text=True, check=True, cwd=workspace).stdout
    assert str(workspace) in imported  # the installed copy, not the source tree
    assert sim.stop() == 0


def test_launch_file_parses_and_names_what_exists():
    """launch is not installable here: check the file's structure, executables and defaults statically."""
    path = ROOT / "launch" / "gear_dynamics.launch.py"
    tree = ast.parse(path.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    named = {kw.arg: kw.value for c in calls for kw in c.keywords}
    executables = {kw.value.value for c in calls for kw in c.keywords
                   if kw.arg == "executable" and isinstance(kw.value, ast.Constant)}
    setup = (ROOT / "setup.py").read_text()
    for exe in executables:
        assert f"{exe} = gear_dynamics_ros" in setup, f"launch names {exe}, which setup.py does not install"
    assert "sim_node" in executables
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert "package" in named
    for c in calls:
        if getattr(c.func, "id", getattr(c.func, "attr", "")) == "DeclareLaunchArgument":
            assert c.args and isinstance(c.args[0], ast.Constant)
    assert "paper.yaml" in path.read_text() and (ROOT / "config" / "paper.yaml").is_file()
