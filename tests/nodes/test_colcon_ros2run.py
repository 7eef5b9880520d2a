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
import time
from pathlib import Path

import pytest

from tests.support import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: the first message of a node's first start after a build or set-up, from its launch (s)
FIRST_MESSAGE_S = 10.0
SKIP_DIRS = {".venv", ".git", "build", "install", "log", "__pycache__", "docs", ".pytest_cache", "recordings"}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "gear_dynamics_ros"
    shutil.copytree(ROOT, src, ignore=lambda d, names: [n for n in names if n in SKIP_DIRS or n.endswith(".egg-info")])
    colcon = Path(sys.executable).with_name("colcon")
    env = dict(os.environ)
    env["PATH"] = f"{colcon.parent}{os.pathsep}{env.get('PATH', '')}"
    start = time.monotonic()
    r = subprocess.run([str(colcon), "build", "--packages-select", "gear_dynamics_ros"], cwd=ws, env=env,
                       capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    print(f"colcon build, the kernels' compile included: {time.monotonic() - start:.1f} s")
    return ws / "install" / "gear_dynamics_ros"


def ament_env(prefix: Path) -> dict[str, str]:
    env = dict(os.environ)
    site = next(prefix.glob("lib/python3*/site-packages"))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", sys.prefix)])
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def test_colcon_installs_the_ament_layout(workspace):
    for exe in ("sim_node", "fleet_node", "analysis_node", "recorder_node", "condition_node", "view_node"):
        assert (workspace / "lib" / "gear_dynamics_ros" / exe).is_file(), exe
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
    site = next(workspace.glob("lib/python3*/site-packages")) / "gear_dynamics_ros"
    for module in ("solver/kernel", "sensor/kernels"):  # compiled by the build (setup.py's install step)
        assert list((site / module).parent.glob(f"__pycache__/{Path(module).name}.*.nbi")), module
    started = time.monotonic()
    sim, probe = launch(command=[str(exe)], env=env)
    probe.spin_until(lambda: probe.samples, FIRST_MESSAGE_S + 20, "the first message of the colcon-installed node",
                     sim)
    first = time.monotonic() - started
    print(f"first mesh_displacement message {first:.2f} s after the launch of the colcon-installed node")
    assert first < FIRST_MESSAGE_S, f"first message after {first:.1f} s"
    assert "not compiled yet" not in sim.stderr()
    probe.spin_until(lambda: probe.sample_count() > 5000, 60, "5000 samples from the colcon-installed node", sim)
    diag = probe.wait_diagnostics(lambda d: True, sim, "diagnostics")
    assert diag["dropped_samples"] == "0" and diag["skips"] == "0", diag  # nothing loaded after the clock started
    assert probe.descriptions and probe.descriptions[-1]["columns"][1] == "x_s1p1"
    imported = subprocess.run([sys.executable, "-c", "import gear_dynamics_ros; print(gear_dynamics_ros.__file__)"],
                              env=env, capture_output=True, text=True, check=True, cwd=workspace).stdout
    assert str(workspace) in imported  # the installed copy, not the source tree
    assert sim.stop() == 0


@pytest.mark.parametrize("name, source", [("gear_dynamics.launch.py", "sim_node"), ("fleet.launch.py", "fleet_node")])
def test_launch_file_parses_and_names_what_exists(name, source):
    """launch is not installable here: check the file's structure, executables and defaults statically."""
    path = ROOT / "launch" / name
    tree = ast.parse(path.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    named = {kw.arg: kw.value for c in calls for kw in c.keywords}
    executables = {kw.value.value for c in calls for kw in c.keywords
                   if kw.arg == "executable" and isinstance(kw.value, ast.Constant)}
    setup = (ROOT / "setup.py").read_text()
    for exe in executables:
        assert f"{exe} = gear_dynamics_ros" in setup, f"launch names {exe}, which setup.py does not install"
    assert source in executables
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert "package" in named
    for c in calls:
        if getattr(c.func, "id", getattr(c.func, "attr", "")) == "DeclareLaunchArgument":
            assert c.args and isinstance(c.args[0], ast.Constant)
    assert "paper.yaml" in path.read_text() and (ROOT / "config" / "paper.yaml").is_file()


def test_an_uncompiled_install_says_so_at_once(tmp_path, ros_env):
    """A copy without numba's cache (a bare pip install): the node warns at once, with the time it expects,
    and compiles before its clock starts (the compile itself is not waited for here)."""
    copy = tmp_path / "site" / "gear_dynamics_ros"
    shutil.copytree(ROOT / "gear_dynamics_ros", copy, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "config", tmp_path / "site" / "share" / "gear_dynamics_ros" / "config")
    env = dict(ros_env["env"], PYTHONPATH=str(tmp_path / "site"))
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node", "--ros-args",
                             "--params-file", str(ROOT / "config" / "paper.yaml")], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        said = time.monotonic() - started
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert "not compiled yet" in line and "compiling them now" in line and "gear-dynamics warmup" in line, line
    assert said < FIRST_MESSAGE_S, f"said after {said:.1f} s"
