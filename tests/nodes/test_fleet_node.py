"""fleet_node over real DDS, in its own process: namespaced streams equal to single sim_node runs, the ground
truth against the parameters in force, fleet-wide and per-gearbox inputs, refusals in one line."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from tests.support import MATCH_TIMEOUT_S, PAPER, ROOT, SimProcess, clean_up

pytestmark = pytest.mark.ros


class FleetProcess(SimProcess):
    """fleet_node started with ``python -m`` and the paper preset."""

    def __init__(self, env, logs, args):
        super().__init__(env, logs, list(args), [sys.executable, "-m", "gear_dynamics_ros.nodes.fleet_node"])


class TopicProbe:
    """Raw subscriptions to the given Float64MultiArray topics (rows kept by topic) and String topics (kept)."""

    def __init__(self, domain: int, tables=(), strings=()):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, String

        from gear_dynamics_ros.nodes import messages

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("fleet_test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.rows: dict[str, list[np.ndarray]] = {t: [] for t in tables}
        self.strings: dict[str, list[dict]] = {t: [] for t in strings}
        data = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for t in tables:
            self.node.create_subscription(Float64MultiArray, t, lambda d, t=t: self.rows[t].append(
                messages.rows_from_cdr(d)), data, raw=True)
        for t in strings:
            self.node.create_subscription(String, t, lambda m, t=t: self.strings[t].append(json.loads(m.data)),
                                          latched)

    def spin_until(self, predicate, timeout: float, what: str, proc=None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            result = predicate()
            if result:
                return result
            if proc is not None and not proc.alive():
                pytest.fail(f"{what}: the node exited ({proc.proc.returncode}): {proc.stderr()[-2000:]}")
        pytest.fail(f"timed out waiting for {what}")

    def table(self, topic: str) -> np.ndarray:
        return np.concatenate(self.rows[topic]) if self.rows[topic] else np.empty((0, 0))

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _by_time(rows: np.ndarray) -> dict[float, np.ndarray]:
    return {float(r[0]): r for r in rows}


def _common(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a and b at the sample times both hold (a subscriber may miss batches when the node runs
    as fast as it goes), in time order."""
    ra, rb = _by_time(a), _by_time(b)
    times = sorted(set(ra) & set(rb))
    return np.array([ra[t] for t in times]), np.array([rb[t] for t in times])


@pytest.fixture
def started(ros_env):
    made = []
    yield made
    clean_up(made)


def test_a_gearbox_streams_what_sim_node_streams_alone(ros_env, tmp_path, started):
    """gearbox_02 of a fleet file (a planet fault, its own speed) publishes, sample for sample, what a single
    sim_node given the same overrides and noise seed publishes; gearbox_01 and gearbox_03 (the same base,
    other seeds) have equal mesh displacements and different accelerometer noise."""
    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(textwrap.dedent(f"""\
        fleet:
          base: {PAPER}
          gearboxes:
            - {{}}
            - {{fault_gear: planet, fault_planet: 2, fault_severity: 0.4, input_speed: 2500.0}}
            - {{}}
        """))
    streams = "streams:=[mesh_displacement,accelerometer,poincare]"
    topics = [f"/gearbox_0{i}/{s}" for i in (1, 2, 3) for s in ("mesh_displacement", "accelerometer")]
    probe = TopicProbe(ros_env["domain"], tables=[*topics, "/mesh_displacement", "/accelerometer"],
                       strings=["/gearbox_02/mesh_displacement/description"])
    started.append(probe)
    fleet = FleetProcess(ros_env["env"], ros_env["logs"], ["-p", f"fleet_file:={fleet_file}", "-p", "realtime:=false",
                                                            "-p", streams])
    started.append(fleet)
    probe.spin_until(lambda: all(len(probe.rows[t]) >= 30 for t in topics), 90, "30 batches of every gearbox", fleet)
    assert fleet.stop() == 0
    description = probe.strings["/gearbox_02/mesh_displacement/description"][-1]
    assert description["streams"] == ["mesh_displacement", "poincare", "accelerometer"]
    assert list(description["sensor_topics"]) == ["accelerometer"]  # what is published, no more
    assert description["parameters"]["fault_gear"] == "planet" and description["parameters"]["accelerometer_seed"] == 100
    single = SimProcess(ros_env["env"], ros_env["logs"], [
        "-p", "realtime:=false", "-p", "fault_gear:=planet", "-p", "fault_planet:=2", "-p", "fault_severity:=0.4",
        "-p", "input_speed:=2500.0", "-p", "accelerometer_seed:=100", "-p", streams])
    started.append(single)
    probe.spin_until(lambda: len(probe.rows["/mesh_displacement"]) >= 30 and len(probe.rows["/accelerometer"]) >= 30,
                     90, "30 batches of the single sim_node", single)
    assert single.stop() == 0
    for name in ("mesh_displacement", "accelerometer"):
        a, b = _common(probe.table(f"/gearbox_02/{name}"), probe.table(f"/{name}"))
        assert len(a) >= 5000, f"{name}: only {len(a)} common samples"
        np.testing.assert_array_equal(a, b)
    x1, x3 = _common(probe.table("/gearbox_01/mesh_displacement"), probe.table("/gearbox_03/mesh_displacement"))
    assert len(x1) >= 5000
    np.testing.assert_array_equal(x1, x3)
    a1, a3 = _common(probe.table("/gearbox_01/accelerometer"), probe.table("/gearbox_03/accelerometer"))
    noise = a1[:, 1] - a3[:, 1]
    assert np.std(noise) > 0.01 * np.std(a1[:, 1])  # the seeds differ
    x2, x1 = _common(probe.table("/gearbox_02/mesh_displacement"), probe.table("/gearbox_01/mesh_displacement"))
    assert len(x2) == 0 or not np.array_equal(x2, x1)  # the faulty gearbox is not a copy of the healthy one


def _severity(t: float) -> float:
    """The fleet file's law below, written out: linear from 0.1 to 0.5 over 2 s, then held."""
    return 0.1 + 0.4 * min(t / 2.0, 1.0)


def test_ground_truth_follows_the_laws_and_the_inputs(ros_env, tmp_path, started):
    """A generated fleet (2 healthy, 1 faulty at 0.3, 1 degrading): each ground_truth labels what is in force;
    the degrading gearbox's severity follows its law in simulated time; a parameter set on one gearbox and a
    fleet-wide speed message show in the labels; a bad speed on one gearbox is refused and the fleet goes on."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(textwrap.dedent("""\
        fleet:
          generate:
            - {healthy: 2}
            - {faulty: 1, fault_gear: sun, severities: [0.3]}
            - {degrading: 1, fault_gear: ring, law: linear, from: 0.1, to: 0.5, over_s: 2.0}
        """))
    truths = [f"/gearbox_0{i}/ground_truth" for i in range(1, 5)]
    probe = TopicProbe(ros_env["domain"], tables=["/gearbox_04/accelerometer"], strings=truths)
    started.append(probe)
    fleet = FleetProcess(ros_env["env"], ros_env["logs"], ["-p", f"fleet_file:={fleet_file}", "-p", "realtime:=false",
                                                            "-p", "update_period_s:=0.25"])
    started.append(fleet)
    probe.spin_until(lambda: all(probe.strings[t] for t in truths), MATCH_TIMEOUT_S, "every ground truth", fleet)
    first = [probe.strings[t][0] for t in truths]
    assert [f["gearbox"] for f in first] == ["gearbox_01", "gearbox_02", "gearbox_03", "gearbox_04"]
    assert [f["healthy"] for f in first] == [True, True, False, False]
    assert first[2]["fault_gear"] == "sun" and first[2]["fault_severity"] == 0.3
    assert first[3]["fault_gear"] == "ring" and first[3]["degradation"]["law"] == "linear"
    degrading = probe.strings[truths[3]]
    probe.spin_until(lambda: any(d["fleet_time_s"] >= 2.0 for d in degrading), 120, "the law's end", fleet)
    for d in degrading:
        assert d["fault_severity"] == pytest.approx(_severity(d["fleet_time_s"]), abs=1e-12), d
    assert max(d["fault_severity"] for d in degrading) == pytest.approx(0.5)
    assert len({round(d["fault_severity"], 9) for d in degrading}) >= 5  # it grew in steps of update_period_s

    # the parameter in force on gearbox_04 is what its ground truth says
    client = probe.node.create_client(__import__("rcl_interfaces.srv", fromlist=["GetParameters"]).GetParameters,
                                      "/gearbox_04/sim_node/get_parameters")
    assert client.wait_for_service(timeout_sec=MATCH_TIMEOUT_S)
    from rcl_interfaces.srv import GetParameters, SetParameters

    future = client.call_async(GetParameters.Request(names=["fault_severity"]))
    probe.spin_until(future.done, MATCH_TIMEOUT_S, "get_parameters")
    assert future.result().values[0].double_value == pytest.approx(0.5)

    # one gearbox's parameter change: a planet fault on gearbox_01, labelled at once
    setter = probe.node.create_client(SetParameters, "/gearbox_01/sim_node/set_parameters")
    assert setter.wait_for_service(timeout_sec=MATCH_TIMEOUT_S)
    before = len(probe.strings[truths[0]])
    future = setter.call_async(SetParameters.Request(parameters=[
        Parameter("fault_gear", value="planet").to_parameter_msg(),
        Parameter("fault_severity", value=0.2).to_parameter_msg()]))
    probe.spin_until(future.done, MATCH_TIMEOUT_S, "set_parameters")
    assert all(r.successful for r in future.result().results), future.result().results
    probe.spin_until(lambda: any(not d["healthy"] for d in probe.strings[truths[0]][before:]), MATCH_TIMEOUT_S,
                     "gearbox_01's new labels", fleet)
    new = probe.strings[truths[0]][-1]
    assert new["fault_gear"] == "planet" and new["fault_severity"] == 0.2 and new["faulty"]
    assert all(d["healthy"] for d in probe.strings[truths[1]])  # its neighbour untouched
    future = setter.call_async(SetParameters.Request(parameters=[Parameter("max_backlog", value=2.0).to_parameter_msg()]))
    probe.spin_until(future.done, MATCH_TIMEOUT_S, "set_parameters")
    (result,) = future.result().results
    assert not result.successful and "set it on /fleet_node" in result.reason  # one schedule for all

    # a fleet-wide speed, then a refused one on gearbox_02 alone
    speed = probe.node.create_publisher(Float64, "/speed", 10)
    bad = probe.node.create_publisher(Float64, "/gearbox_02/speed", 10)
    probe.spin_until(lambda: speed.get_subscription_count() > 0 and bad.get_subscription_count() > 0,
                     MATCH_TIMEOUT_S, "the speed subscriptions", fleet)
    speed.publish(Float64(data=2600.0))
    probe.spin_until(lambda: all(probe.strings[t][-1]["input_speed_rad_s"] == pytest.approx(2600.0) for t in truths),
                     MATCH_TIMEOUT_S, "every gearbox at 2600 rad/s", fleet)
    bad.publish(Float64(data=-5.0))
    n = len(probe.rows["/gearbox_04/accelerometer"])
    probe.spin_until(lambda: len(probe.rows["/gearbox_04/accelerometer"]) > n + 20, MATCH_TIMEOUT_S,
                     "the fleet going on", fleet)
    assert fleet.alive()
    assert fleet.stop() == 0
    assert "refused topic 'speed'" in fleet.stderr()


@pytest.mark.parametrize("content, words", [
    ("fleet:\n  gearboxes:\n    - {fault_severty: 0.2}\n",
     "unknown parameter 'fault_severty'; nearest known: 'fault_severity'"),
    ("fleet:\n  generate:\n    - {degrading: 1, fault_gear: sun, law: cubic, from: 0, to: 0.5, over_s: 3}\n",
     "law = 'cubic': allowed: one of linear, exponential"),
    ("fleet:\n  gearboxes:\n    - {xi: -1.0}\n", "gearboxes[0]: xi"),
    ("fleet:\n  gearboxes:\n    - {}\n    - {speed_profile: [[0, 2000.0], [1.0, 1.0e+9]]}\n",
     "gearbox_02: speed_profile: input_speed"),
])
def test_a_bad_fleet_file_is_refused_in_one_line(ros_env, tmp_path, content, words):
    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(content)
    done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.fleet_node", "--ros-args",
                           "-p", f"fleet_file:={fleet_file}"], check=False, cwd=ROOT, env=ros_env["env"], capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 1
    fatal = [line for line in done.stderr.splitlines() if "[FATAL]" in line]
    assert len(fatal) == 1 and words in fatal[0] and str(fleet_file) in fatal[0], done.stderr


def test_recorder_records_a_fleet_and_analyze_reads_one_gearbox(ros_env, tmp_path, started):
    """recorder_node with namespaces gearbox_* records every gearbox of a running fleet into split files; each
    gearbox's accelerometer reads back without a gap across the files, its ground truth is in every file from
    the one where it came on; analyze --namespace gearbox_02 --gear planet finds planet 2 of the faulty
    gearbox, whose FM4 there is well above the healthy neighbour's."""
    from gear_dynamics_ros.nodes import messages
    from gear_dynamics_ros.recording.reader import McapRecording
    from tests.support import AnalysisProcess

    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(textwrap.dedent("""\
        fleet:
          set: {xi: 0.12}
          gearboxes:
            - {}
            - {fault_gear: planet, fault_planet: 2, fault_severity: 0.8}
            - {}
        """))
    rec_dir = tmp_path / "rec"
    recorder = AnalysisProcess(ros_env["env"], ros_env["logs"], [
        "-p", f"record_dir:={rec_dir}", "-p", "namespaces:=[gearbox_*]", "-p", "record_split_duration_s:=2.0"],
        "recorder_node")
    started.append(recorder)
    probe = TopicProbe(ros_env["domain"], tables=["/gearbox_03/accelerometer"])
    started.append(probe)
    fleet = FleetProcess(ros_env["env"], ros_env["logs"], ["-p", f"fleet_file:={fleet_file}"])
    started.append(fleet)
    probe.spin_until(lambda: len(probe.rows["/gearbox_03/accelerometer"]) >= 450, 60, "4.5 s of the fleet", fleet)
    assert fleet.stop() == 0
    assert recorder.stop() == 0, recorder.stderr()[-2000:]
    files = sorted(str(f) for f in rec_dir.glob("*.mcap"))
    assert len(files) >= 2, files
    for k in (1, 2, 3):
        rows = np.concatenate([messages.decode_rows(m.message) for f in files for m in
                               McapRecording(f).messages([f"/gearbox_0{k}/accelerometer"])])
        steps = np.diff(rows[:, 0]) * 51200.0
        assert len(rows) > 3 * 51200 and np.allclose(steps, 1.0, atol=1e-6), (k, len(rows), steps.max())
    # every gearbox's labels: from the file where they first came (discovery decides which) in every later one
    for k in (1, 2, 3):
        held = [bool(list(McapRecording(f).messages([f"/gearbox_0{k}/ground_truth"]))) for f in files]
        assert any(held) and all(held[held.index(True):]), (k, held)
    labels = [json.loads(m.message.data) for m in McapRecording(files[-1]).messages(["/gearbox_02/ground_truth"])]
    assert labels and labels[0]["faulty"] and labels[0]["fault_planet"] == 2

    def analyze(namespace: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "analyze", *files, "--out",
                               str(tmp_path / namespace), "--namespace", namespace, "--gear", "planet"], check=False,
                              cwd=ROOT, env=ros_env["env"], capture_output=True, text=True, timeout=300)

    faulty, healthy = analyze("gearbox_02"), analyze("gearbox_01")
    assert faulty.returncode == 0 and healthy.returncode == 0, faulty.stderr + healthy.stderr
    fm4 = json.loads(faulty.stdout)["condition"]["fm4"]
    neighbour = json.loads(healthy.stdout)["condition"]["fm4"]
    assert max(range(3), key=fm4.__getitem__) == 1 and fm4[1] > 1.5 * max(fm4[0], fm4[2]), fm4
    assert fm4[1] > 1.5 * neighbour[1], (fm4, neighbour)
    # without a namespace: one line naming the gearboxes
    done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "analyze", *files, "--out",
                           str(tmp_path / "none")], check=False, cwd=ROOT, env=ros_env["env"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2 and "/gearbox_01, /gearbox_02, /gearbox_03: choose one with --namespace" in \
        done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_live_fleet_runs_and_summarises_each_gearbox(ros_env, tmp_path):
    """gear-dynamics live --fleet: a bounded run of a generated fleet, summarised per gearbox from the recording:
    the labels as the file gives them, the same samples for every gearbox, no gaps."""
    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text("fleet:\n  generate:\n    - {healthy: 2}\n"
                          "    - {faulty: 1, fault_gear: ring, severities: [0.5]}\n")
    done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "live", "--fleet", str(fleet_file),
                           "--seconds", "2", "--record-dir", str(tmp_path / "rec"), "--json"], check=False, cwd=ROOT,
                          env=ros_env["env"], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    summary = json.loads(done.stdout[done.stdout.index("{"):])
    boxes = summary["gearboxes"]
    assert list(boxes) == ["gearbox_01", "gearbox_02", "gearbox_03"]
    assert [b["labels"]["healthy"] for b in boxes.values()] == [True, True, False]
    assert boxes["gearbox_03"]["labels"]["fault_gear"] == "ring" and boxes["gearbox_03"]["labels"]["fault_severity"] == 0.5
    assert all(b["samples"] > 51200 and b["sample_gaps"] == 0 for b in boxes.values()), boxes
    assert summary["fleet"]["gearboxes"] == "3" and summary["exit_codes"] == {"recorder_node": 0, "fleet_node": 0}
    refused = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "live", "--fleet", str(fleet_file),
                              "--set", "xi=0.2"], check=False, cwd=ROOT, env=ros_env["env"], capture_output=True,
                             text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert refused.returncode != 0 and "put per-gearbox overrides in the fleet file" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr


def test_the_package_consumers_work_on_one_gearbox_by_namespace(ros_env, tmp_path, started):
    """analysis_node and condition_node, unchanged, each on one gearbox of a fleet with a namespace remap:
    analysis_node classifies gearbox_01's motion (its statuses named by its namespace, reading gearbox_01's
    simulation status), condition_node finds the faulty planet 3 of gearbox_02 live."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    from tests.support import AnalysisProcess

    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text("fleet:\n  set: {xi: 0.12}\n  gearboxes:\n    - {}\n"
                          "    - {fault_gear: planet, fault_planet: 3, fault_severity: 0.8}\n")
    probe = TopicProbe(ros_env["domain"])
    started.append(probe)
    motion, conditions, statuses = [], [], set()
    probe.node.create_subscription(String, "/gearbox_01/motion", lambda m: motion.append(json.loads(m.data)), 10)
    probe.node.create_subscription(String, "/gearbox_02/condition", lambda m: conditions.append(json.loads(m.data)),
                                   10)
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: statuses.update(s.name for s in m.status), 50)
    analysis = AnalysisProcess(ros_env["env"], ros_env["logs"], ["-r", "__ns:=/gearbox_01", "-p", "record:=false",
                                                                "-p", "classify_rate:=4.0"], "analysis_node")
    condition = AnalysisProcess(ros_env["env"], ros_env["logs"], ["-r", "__ns:=/gearbox_02", "-p", "averaging_s:=0.5"],
                                "condition_node")
    fleet = FleetProcess(ros_env["env"], ros_env["logs"], [
        "-p", f"fleet_file:={fleet_file}", "-p", "streams:=[mesh_displacement,poincare,accelerometer,tachometer/pulses]"])
    started += [analysis, condition, fleet]
    probe.spin_until(lambda: len(conditions) >= 2 and any(m["label"] != "settling" for m in motion), 120,
                     "a motion verdict for gearbox_01 and two condition windows of gearbox_02", fleet)
    verdict = next(m for m in motion if m["label"] != "settling")
    assert verdict["label"].startswith("period-") or verdict["label"] in ("quasi-periodic", "chaotic"), verdict
    fm4 = conditions[-1]["indicators"]["fm4"]
    assert int(np.argmax(fm4)) == 2 and fm4[2] > 1.5 * max(fm4[:2]), fm4
    assert {"fleet_node: fleet", "gearbox_01/sim_node: simulation", "gearbox_02/sim_node: simulation",
            "gearbox_01/analysis_node: motion", "gearbox_02/condition_node: condition"} <= statuses, statuses


def test_an_overloaded_fleet_drops_alike_and_says_so(ros_env, started):
    """More gearboxes than the machine runs in real time (24 on 2 cores) with a short backlog limit: the fleet
    skips ahead, says so on its status (WARN) and on every gearbox's, and every gearbox has integrated the same
    samples: none falls behind the others."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    count = 24
    probe = TopicProbe(ros_env["domain"])
    started.append(probe)
    fleet_status: list = []
    gearboxes: dict[str, dict[str, str]] = {}  # the last message's statuses
    warned_boxes: set[str] = set()

    def on_diag(msg) -> None:
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == "fleet_node: fleet":
                fleet_status.append((s.level, s.message, values))
            elif s.name.endswith("/sim_node: simulation"):
                gearboxes[s.name] = values
                if s.level == DiagnosticStatus.WARN and "cannot keep up" in s.message:
                    warned_boxes.add(s.name)

    probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    fleet = FleetProcess(ros_env["env"], ros_env["logs"], ["-p", f"count:={count}", "-p", "max_backlog:=0.05"])
    started.append(fleet)
    probe.spin_until(lambda: any(v.get("skips", "0") != "0" for _, _, v in fleet_status), 120,
                     "the fleet skipping ahead", fleet)
    warned = [(lvl, text) for lvl, text, v in fleet_status if v.get("skips", "0") != "0"]
    assert any(lvl == DiagnosticStatus.WARN and "cannot keep up" in text and "every gearbox skips ahead alike" in text
               for lvl, text in warned), warned
    probe.spin_until(lambda: len(gearboxes) == count and len(warned_boxes) == count, 30,
                     "every gearbox's status saying so", fleet)
    simulated = {name: float(v["simulated_time_s"]) for name, v in gearboxes.items()}
    # the statuses of one message: every gearbox at the same sample, with the same drops
    assert len(set(simulated.values())) == 1, simulated
    assert len({v["dropped_samples"] for v in gearboxes.values()}) == 1
    assert int(next(iter(gearboxes.values()))["dropped_samples"]) > 0
    assert fleet.stop() == 0
