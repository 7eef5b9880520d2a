"""Start-up and runtime parameter checks shared by every node (nodes/parameter_gate.py), and the same words
from ``gear-dynamics``: unknown keys, whole numbers for floats, bad parameter files, unknown names over
SetParameters."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gear_dynamics_ros.model.parameters import ParameterError, node_blocks
from gear_dynamics_ros.nodes.parameter_gate import CommandLineParameters
from tests.support import MATCH_TIMEOUT_S, ROOT

NODES = ("sim_node", "analysis_node", "recorder_node", "view_node")
#: a node that refuses its parameters must say so well before it could stream (import + declare: seconds)
REFUSAL_TIMEOUT_S = 60


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def run_node(node: str, env: dict, *ros_args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", f"gear_dynamics_ros.nodes.{node}", "--ros-args", "--params-file",
           "config/paper.yaml", *ros_args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=REFUSAL_TIMEOUT_S,
                          check=False, stdin=subprocess.DEVNULL)


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False, stdin=subprocess.DEVNULL)


def one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


# ------------------------------------------------------------------ the command line, without DDS


def test_blocks_match_node_names_as_rcl_does():
    data = {"/**": {"ros__parameters": {"a": 1}}, "sim_node": {"ros__parameters": {"b": 2}},
            "/ns/sim_node": {"ros__parameters": {"c": 3}}, "/*/sim_node": {"ros__parameters": {"d": 4}},
            "/**/sim_node": {"ros__parameters": {"e": {"f": 5}}}, "other": {"ros__parameters": {"g": 6}}}
    assert [k for k, _ in node_blocks(data, "/sim_node")] == ["/**", "sim_node", "/**/sim_node"]
    assert [k for k, _ in node_blocks(data, "/ns/sim_node")] == ["/**", "/ns/sim_node", "/*/sim_node",
                                                                "/**/sim_node"]
    assert dict(node_blocks(data, "/sim_node"))["/**/sim_node"] == {"e.f": 5}  # nested names as ROS 2 has them


def test_own_keys_leave_out_shared_blocks_and_other_nodes(tmp_path):
    f = write(tmp_path, "p.yaml", "/**:\n  ros__parameters:\n    use_sim_time: false\n    zz: 1\n"
                                  "sim_node:\n  ros__parameters:\n    xi: 0.2\n"
                                  "analysis_node:\n  ros__parameters:\n    yy: 1\n")
    cl = CommandLineParameters.from_args(["prog", "--ros-args", "--params-file", str(f), "-p", "omega_m:=1",
                                          "-p", "analysis_node:welch_length:=16", "--", "--not-ros"])
    keys = [name for name, _ in cl.own_keys("/sim_node")]
    assert keys == ["xi", "omega_m"]
    assert cl.values("/sim_node") == {"use_sim_time": False, "zz": 1, "xi": 0.2, "omega_m": 1}
    assert cl.values("/analysis_node")["welch_length"] == 16


def test_remaps_move_the_node(tmp_path):
    f = write(tmp_path, "p.yaml", "/left/gear:\n  ros__parameters:\n    xi: 0.2\n")
    cl = CommandLineParameters.from_args(["--ros-args", "-r", "__node:=gear", "-r", "__ns:=/left",
                                          "--params-file", str(f)])
    assert cl.fqn("sim_node") == "/left/gear" and cl.own_keys(cl.fqn("sim_node"))[0][0] == "xi"


@pytest.mark.parametrize(("content", "needles"), [
    (None, ("cannot read parameter file", "No such file")),
    (b"sim_node:\n  ros__parameters:\n    xi: [0.1,\n", ("not valid YAML", "line 4, column 1")),
    (b"sim_node:\n  ros__parameters:\n    xi: 0.1  # \xff\xfe\n", ("not UTF-8", "line 3")),
    (b"- a\n- b\n", ("expected a mapping", "list")),
    (b"sim_node:\n  xi: 0.1\n", ("block 'sim_node' has no 'ros__parameters'",)),
])
def test_bad_files_are_one_line_errors(tmp_path, content, needles):
    path = tmp_path / "p.yaml"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ParameterError) as info:
        CommandLineParameters.from_args(["--ros-args", "--params-file", str(path)])
    text = str(info.value)
    assert "\n" not in text and str(path) in text and all(n in text for n in needles), text


# ------------------------------------------------------------------ each node, started for real


@pytest.mark.parametrize("node", NODES)
def test_unknown_key_in_own_block_refuses_start(ros_env, tmp_path, node):
    key, near = {"sim_node": ("xii", "xi"), "analysis_node": ("welch_lenght", "welch_length"),
                 "recorder_node": ("record_dirr", "record_dir"), "view_node": ("waveform_rat", "waveform_rate")}[node]
    bad = write(tmp_path, "bad.yaml", f"{node}:\n  ros__parameters:\n    {key}: 1\n")
    result = run_node(node, ros_env["env"], "--params-file", str(bad))
    assert result.returncode != 0
    line = one_line(result.stderr)
    assert f"unknown parameter '{key}'" in line and f"nearest known: '{near}'" in line and str(bad) in line, line
    assert result.stdout.strip() == ""  # it never started: no 'simulating'/'recording' line


@pytest.mark.parametrize("node", NODES)
def test_unknown_p_override_refuses_start(ros_env, node):
    result = run_node(node, ros_env["env"], "-p", "no_such_parameter:=1")
    assert result.returncode != 0
    assert "unknown parameter 'no_such_parameter'" in one_line(result.stderr)


@pytest.mark.parametrize("node", NODES)
def test_malformed_file_is_one_line(ros_env, tmp_path, node):
    bad = write(tmp_path, "bad.yaml", b"sim_node:\n  ros__parameters:\n    xi: [0.1,\n")
    result = run_node(node, ros_env["env"], "--params-file", str(bad))
    assert result.returncode != 0
    line = one_line(result.stderr)
    assert str(bad) in line and "not valid YAML" in line and "line 4" in line, line
    missing = tmp_path / "missing.yaml"
    result = run_node(node, ros_env["env"], "--params-file", str(missing))
    assert result.returncode != 0 and "cannot read parameter file" in one_line(result.stderr)


def test_cli_says_the_same_words(ros_env, tmp_path):
    for name, text in (("unknown.yaml", "sim_node:\n  ros__parameters:\n    xii: 0.05\n"),
                       ("bad.yaml", "sim_node:\n  ros__parameters:\n    xi: [0.1,\n")):
        path = write(tmp_path, name, text)
        node = run_node("sim_node", ros_env["env"], "--params-file", str(path))
        offline = cli("simulate", "--config", "config/paper.yaml", "--config", str(path), "--periods", "5")
        assert node.returncode != 0 and offline.returncode == 2
        node_words = one_line(node.stderr).split("invalid parameters: ", 1)[1]
        cli_words = one_line(offline.stderr).split("error: ", 1)[1]
        assert node_words == cli_words, (node_words, cli_words)


def test_cli_non_utf8_config_is_one_line(tmp_path):
    path = write(tmp_path, "latin.yaml", b"sim_node:\n  ros__parameters:\n    xi: 0.1  # \xe9\n")
    result = cli("simulate", "--config", "config/paper.yaml", "--config", str(path), "--periods", "5")
    assert result.returncode == 2 and "not UTF-8" in one_line(result.stderr)


def test_shared_block_keys_for_other_nodes_are_accepted(tmp_path):
    path = write(tmp_path, "shared.yaml", "/**:\n  ros__parameters:\n    welch_length: 4096\n    xi: 0.12\n")
    result = cli("simulate", "--config", "config/paper.yaml", "--config", str(path), "--periods", "5")
    assert result.returncode == 0, result.stderr
    assert "xi = 0.12" in result.stdout


def test_whole_numbers_for_floats_and_unknown_names_at_runtime(launch, tmp_path):
    """xi: 1 in a file streams with xi = 1.0 (rclpy would refuse the integer); over SetParameters an integer for a
    float is taken, and an unknown name is refused by name, logged and counted."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    ints = write(tmp_path, "ints.yaml", "sim_node:\n  ros__parameters:\n    xi: 1\n    k_sp: [450000000, 410000000]\n")
    sim, probe = launch("--params-file", str(ints))
    probe.wait_matched(sim)
    diag = probe.wait_diagnostics(lambda d: True, sim, "diagnostics", timeout=MATCH_TIMEOUT_S)
    assert float(diag["xi"]) == 1.0

    setter = probe.node.create_client(SetParameters, "/sim_node/set_parameters")
    getter = probe.node.create_client(GetParameters, "/sim_node/get_parameters")
    for client in (setter, getter):
        probe.spin_until(client.service_is_ready, MATCH_TIMEOUT_S, client.srv_name, sim)

    def call(client, request):
        future = client.call_async(request)
        probe.spin_until(future.done, 15, f"the {client.srv_name} response", sim)
        return future.result()

    whole = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0)
    result = call(setter, SetParameters.Request(parameters=[ParameterMsg(name="xi", value=whole)])).results[0]
    assert result.successful, result.reason
    value = call(getter, GetParameters.Request(names=["xi"])).values[0]
    assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 0.0

    unknown = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.05)
    result = call(setter, SetParameters.Request(parameters=[ParameterMsg(name="xii", value=unknown)])).results[0]
    assert not result.successful
    assert "unknown parameter 'xii'" in result.reason and "nearest known: 'xi'" in result.reason, result.reason
    diag = probe.wait_diagnostics(lambda d: "xii" in d["last_refused_input"], sim, "the refused xii")
    assert int(diag["refused_inputs"]) == 1
    assert "refused" in sim.stderr() and "xii" in sim.stderr()
    names = call(getter, GetParameters.Request(names=["xii"])).values
    assert all(v.type == ParameterType.PARAMETER_NOT_SET for v in names)  # never declared by the refusal
    assert sim.alive()


def test_replay_bad_parameter_file_is_one_line(ros_env, tmp_path):
    bad = write(tmp_path, "bad.yaml", b"replay:\n  ros__parameters:\n    a: [1,\n")
    result = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.replay", str(tmp_path / "x.mcap"),
                             "--ros-args", "--params-file", str(bad)], cwd=ROOT, env=ros_env["env"],
                            capture_output=True, text=True, timeout=REFUSAL_TIMEOUT_S, check=False)
    assert result.returncode == 2
    line = one_line(result.stderr)
    assert str(bad) in line and "not valid YAML" in line, line
