"""The README and the docs: every command they show runs as written after set-up, every link resolves.

Commands are the lines of fenced ``bash`` (or ``sh``, or unlabelled) blocks that begin with
``.venv/bin/``, ``bash ``, ``gear-dynamics`` or ``ros2 ``; output goes in ``text`` blocks.
Nothing expensive is run: executables must exist in the venv, ``gear-dynamics`` and
``replay`` arguments must pass the real argument parsers, script flags must be the script's,
node parameters (``-p name:=value``) must be declared by that node and allowed, and files of
the repository named in a command must exist. Lines that need a full ROS install (``ros2``)
must say so (``# needs a full ROS install``) and sit in a block with the equivalent that
runs here.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import itertools
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "bench" / "README.md"]
ROS_MARK = "# needs a full ROS install"
COMMAND_BLOCKS = ("bash", "sh", "shell", "")
PREFIXES = (".venv/bin/", "bash ", "gear-dynamics", "ros2 ")
#: folders of the repository: a command argument under one of them names a file that must exist
REPO_DIRS = ("config/", "docs/", "bench/", "tests/", "scripts/", "launch/", "gear_dynamics_ros/")
#: flags whose value is a file or folder the command writes (need not exist)
OUTPUT_FLAGS = {"--out", "--plot", "--figure", "--record-dir", "-o"}
NODES = ("sim_node", "analysis_node", "recorder_node", "condition_node", "fleet_node")


@dataclass(frozen=True)
class Command:
    path: Path
    line: int  # 1-based, in path
    text: str  # the command as written (continuations joined), comments kept
    block: int  # index of its fenced block in the file

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}: {self.text}"


def fenced_blocks(text: str) -> list[tuple[str, int, list[str]]]:
    """(language, line of the first content line, lines) of each fenced block."""
    blocks, lang, start, lines = [], None, 0, []
    for i, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if lang is None and stripped.startswith("```"):
            lang, start, lines = stripped[3:].strip().lower(), i + 1, []
        elif lang is not None and stripped.startswith("```"):
            blocks.append((lang, start, lines))
            lang = None
        elif lang is not None:
            lines.append(line)
    return blocks


def commands(path: Path, text: str | None = None) -> list[Command]:
    text = path.read_text() if text is None else text
    found = []
    for index, (lang, start, lines) in enumerate(fenced_blocks(text)):
        if lang not in COMMAND_BLOCKS:
            continue
        joined, first = "", None
        for offset, line in enumerate(lines):
            first = start + offset if first is None else first
            if line.rstrip().endswith("\\"):
                joined += line.rstrip()[:-1] + " "
                continue
            joined = (joined + line).strip()
            if joined.startswith(PREFIXES):
                found.append(Command(path, first, joined, index))
            joined, first = "", None
    return found


def simple_commands(text: str) -> list[list[str]]:
    """The argument lists of a shell line's simple commands (split at && || | ;), redirections dropped."""
    lexer = shlex.shlex(text, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    lexer.commenters = "#"
    parts: list[list[str]] = [[]]
    tokens = list(lexer)
    skip = False
    for token in tokens:
        if skip:
            skip = False
        elif token in ("&&", "||", "|", ";"):
            parts.append([])
        elif token in (">", ">>", "<", "2>"):
            skip = True
        else:
            parts[-1].append(token)
    return [p for p in parts if p]


# ---------------------------------------------------------------------- the checks of one command


def _declared(node: str) -> dict:
    """name -> ParameterSpec of a node's parameters."""
    if node == "sim_node":
        from gear_dynamics_ros.model.node_parameters import SIM_NODE_PARAMETERS
        from gear_dynamics_ros.model.parameters import PARAMETER_SPECS, ParameterSpec

        # input_speed's range depends on the train (sim_node derives it); here only its kind is checked
        speed = ParameterSpec("input_speed", "float", "rad/s", "angular speed of sun 1", positive=True)
        return {s.name: s for s in (*PARAMETER_SPECS, *SIM_NODE_PARAMETERS, speed)}
    if node == "analysis_node":
        from gear_dynamics_ros.analysis.rolling import SETTINGS
        from gear_dynamics_ros.nodes.analysis_node import NODE_SPECS

        return {s.name: s for s in (*SETTINGS, *NODE_SPECS)}
    if node == "condition_node":
        from gear_dynamics_ros.nodes.condition_node import CONDITION_SPECS

        return {s.name: s for s in CONDITION_SPECS}
    if node == "fleet_node":
        from gear_dynamics_ros.fleet import FLEET_NODE_PARAMETERS

        return {s.name: s for s in FLEET_NODE_PARAMETERS}
    from gear_dynamics_ros.nodes.mcap_recording import RECORD_SPECS
    from gear_dynamics_ros.nodes.recorder_node import NAMESPACES_SPEC

    return {s.name: s for s in (*RECORD_SPECS, NAMESPACES_SPEC)}


def _parse(parser_factory, args: list[str]) -> str | None:
    """None if the parser accepts args (help flags stripped), else what it said."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser_factory().parse_args([a for a in args if a not in ("-h", "--help")])
    except SystemExit as exit_:
        if exit_.code:
            return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit {exit_.code}"
    return None


def _repo_files(args: list[str]) -> list[str]:
    """Arguments that name files of the repository the command reads."""
    named, previous = [], ""
    for arg in args:
        value = arg.split(":=", 1)[1] if ":=" in arg else arg
        if previous not in OUTPUT_FLAGS and value.startswith(REPO_DIRS) and not any(c in value for c in "*?$"):
            named.append(value)
        previous = arg
    return named


def check_simple(argv: list[str], block: list[list[str]]) -> list[str]:
    """What is wrong with one simple command (empty: nothing)."""
    problems = []
    exe = argv[0]
    for name in _repo_files(argv[1:]):
        if not (ROOT / name).exists():
            problems.append(f"{name}: no such file in the repository")
    if exe.startswith("gear-dynamics"):
        return [*problems, "write .venv/bin/gear-dynamics: after set-up the venv is not on PATH"]
    if exe == "bash":
        if len(argv) < 2 or not (ROOT / argv[1]).is_file():
            problems.append(f"bash {argv[1:2]}: no such script")
        return problems
    if exe == "ros2":
        return problems + check_ros2(argv, block)
    if not exe.startswith(".venv/bin/"):
        return problems
    name = exe.removeprefix(".venv/bin/")
    if not (ROOT / exe).exists():
        problems.append(f"{exe}: not in the venv after set-up")
    if name == "gear-dynamics":
        from gear_dynamics_ros.cli import build_parser

        said = _parse(build_parser, argv[1:])
        if said:
            problems.append(f"gear-dynamics refuses the arguments: {said}")
    elif name == "replay":
        from gear_dynamics_ros.nodes.replay import build_parser

        said = _parse(build_parser, argv[1:])
        if said:
            problems.append(f"replay refuses the arguments: {said}")
    elif name in NODES:
        problems += check_ros_args(name, argv[1:])
    elif name == "python":
        problems += check_python(argv[1:])
    return problems


def check_ros_args(node: str, args: list[str]) -> list[str]:
    from gear_dynamics_ros.model.parameters import refusal

    problems = []
    if "--ros-args" not in args:
        return problems
    declared = _declared(node)
    rest = args[args.index("--ros-args") + 1:]
    for flag, value in itertools.pairwise(rest):
        if flag in ("-p", "--param"):
            key, _, text = value.partition(":=")
            spec = declared.get(key)
            if spec is None:
                problems.append(f"{node} declares no parameter {key!r}")
                continue
            reason = refusal(spec, yaml.safe_load(text)) if spec.kind != "str" else None
            if reason:
                problems.append(f"{node} would refuse {value}: {reason}")
        if flag == "--params-file" and not (ROOT / value).is_file():
            problems.append(f"--params-file {value}: no such file")
    return problems


def check_python(args: list[str]) -> list[str]:
    if not args:
        return ["python with nothing to run"]
    if args[0] == "-c":
        try:
            compile(args[1], "<-c>", "exec")
        except SyntaxError as err:
            return [f"python -c does not compile: {err}"]
        return []
    if args[0] == "-m":
        if importlib.util.find_spec(args[1]) is None:
            return [f"python -m {args[1]}: no such module"]
        return check_pytest(args[2:]) if args[1] == "pytest" else []
    script = ROOT / args[0]
    if not script.is_file():
        return [f"{args[0]}: no such script"]
    source = script.read_text()
    own = args[1:args.index("--")] if "--" in args else args[1:]
    return [f"{args[0]} has no option {flag}" for flag in own
            if flag.startswith("--") and f'"{flag.split("=")[0]}"' not in source]


def check_pytest(args: list[str]) -> list[str]:
    problems, files = [], []
    for arg in args:
        if arg.startswith("tests"):
            target = ROOT / arg.split("::")[0]
            if not target.exists():
                problems.append(f"pytest {arg}: no such test path")
            else:
                files += [target] if target.is_file() else sorted(target.rglob("test_*.py"))
    if "-k" in args:
        expression = args[args.index("-k") + 1]
        if re.fullmatch(r"\w+", expression) and files:
            names = " ".join(re.findall(r"def (test_\w+)", " ".join(f.read_text() for f in files)))
            if expression not in names:
                problems.append(f"pytest -k {expression}: matches no test in {[str(f.relative_to(ROOT)) for f in files]}")
    return problems


def check_ros2(argv: list[str], block: list[list[str]]) -> list[str]:
    """A ros2 line names this package's executables and files, and the block has the equivalent run here."""
    problems = []
    checked = [c for c in block if c[0].startswith((".venv/bin/", "bash"))]
    if argv[1:2] == ["run"]:
        from importlib.metadata import entry_points

        scripts = {e.name for e in entry_points(group="console_scripts") if e.value.startswith("gear_dynamics_ros")}
        if argv[2:3] != ["gear_dynamics_ros"] or argv[3] not in scripts:
            problems.append(f"ros2 run {' '.join(argv[2:4])}: not an executable of this package ({sorted(scripts)})")
        elif not any(c[0] == f".venv/bin/{argv[3]}" for c in block):
            problems.append(f"no .venv/bin/{argv[3]} line beside it (the equivalent that runs here)")
        problems += check_ros_args(argv[3], argv[4:]) if argv[3] in NODES else []
    elif argv[1:2] == ["launch"] and (argv[2:3] != ["gear_dynamics_ros"]
                                      or not (ROOT / "launch" / argv[3]).is_file()):
        problems.append(f"ros2 launch {' '.join(argv[2:4])}: no such launch file in launch/")
    if not checked:
        problems.append("no command beside it that runs here (the venv executable)")
    return problems


def check_command(command: Command, block_commands: list[Command]) -> list[str]:
    problems = []
    if command.text.startswith("ros2 ") and ROS_MARK not in command.text:
        problems.append(f"a ros2 line must end with '{ROS_MARK}'")
    block = [argv for c in block_commands for argv in simple_commands(c.text)]
    for argv in simple_commands(command.text):
        problems += check_simple(argv, block)
    return problems


# ---------------------------------------------------------------------- links


def slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    text = re.sub(r"[`*_]{2,}|`", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    in_fence = False
    for line in text.splitlines():
        if line.strip().startswith("```"):
            in_fence = not in_fence
        if not in_fence and (m := re.match(r"#{1,6} (.+)", line)):
            base = slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(text: str) -> list[tuple[int, str]]:
    """(line, target) of every markdown link and image outside code."""
    found = []
    in_fence = False
    for i, line in enumerate(text.splitlines(), start=1):
        if line.strip().startswith("```"):
            in_fence = not in_fence
            continue
        if in_fence:
            continue
        bare = re.sub(r"`[^`]*`", "", line)
        found += [(i, m.group(1)) for m in re.finditer(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", bare)]
    return found


def broken_links(path: Path, text: str | None = None) -> list[str]:
    text = path.read_text() if text is None else text
    problems = []
    for line, target in links(text):
        if re.match(r"[a-z]+:", target):
            continue  # http:, https:, mailto:
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            problems.append(f"{path.name}:{line}: {target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text()):
            problems.append(f"{path.name}:{line}: {target}: no heading with that anchor in {dest.name}")
    return problems


# ---------------------------------------------------------------------- the tests


ALL = [c for p in DOCS for c in commands(p)]


def test_the_docs_show_commands():
    assert len(ALL) > 30, [c.where() for c in ALL]
    assert {p.name for p in DOCS} >= {"README.md", "interfaces.md", "model-and-solver.md", "virtual-sensor.md",
                                       "recording-and-replay.md", "bifurcation.md", "paper-reproduction.md"}


@pytest.mark.parametrize("command", ALL, ids=lambda c: f"{c.path.relative_to(ROOT)}:{c.line}")
def test_command_runs_as_written(command: Command):
    block = [c for c in ALL if c.path == command.path and c.block == command.block]
    problems = check_command(command, block)
    assert not problems, f"{command.where()}\n  " + "\n  ".join(problems)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path: Path):
    assert not broken_links(path), broken_links(path)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_command_hides_in_an_indented_block(path: Path):
    """Indented code blocks are not checked here, so commands go in fenced bash blocks."""
    hidden = []
    in_fence = False
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if line.strip().startswith("```"):
            in_fence = not in_fence
        elif not in_fence and line.startswith("    ") and line.strip().startswith(PREFIXES):
            hidden.append(f"{i}: {line.strip()}")
    assert not hidden, hidden


def test_readme_is_an_entry_point():
    """The two commands first, exactly (.ci/run calls the test command), and about 200 lines."""
    text = (ROOT / "README.md").read_text()
    first = [c.text for c in commands(ROOT / "README.md")][:2]
    assert first == ["bash scripts/bootstrap.sh && .venv/bin/gear-dynamics live",
                     "bash scripts/bootstrap.sh && .venv/bin/python -m pytest"], first
    assert len(text.splitlines()) <= 210


def test_parameter_tables_match_the_code():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import parameter_tables
    finally:
        sys.path.remove(str(ROOT / "docs"))
    text = (ROOT / "docs" / "interfaces.md").read_text()
    assert parameter_tables.render(text) == text, \
        "docs/interfaces.md: parameter tables differ from the code; run .venv/bin/python docs/parameter_tables.py"


# ---- the checker itself catches what it is for


def test_checker_finds_a_broken_link_and_a_missing_anchor(tmp_path: Path):
    page = tmp_path / "page.md"
    (tmp_path / "other.md").write_text("# Other\n\n## A section\n")
    text = "See [other](other.md#a-section), [gone](gone.md), [bad anchor](other.md#nothing), `[x](code.md)`.\n"
    problems = broken_links(page, text)
    assert len(problems) == 2 and "gone.md" in problems[0] and "nothing" in problems[1], problems


def test_checker_refuses_wrong_commands(tmp_path: Path):
    page = tmp_path / "page.md"
    text = "\n".join([
        "```bash",
        ".venv/bin/gear-dynamics simulate --periods 10 --no-such-flag",
        ".venv/bin/gear-dynamics simulate --periods 10 --config config/missing.yaml",
        ".venv/bin/sim_node --ros-args -p xii:=0.1",
        ".venv/bin/sim_node --ros-args -p xi:=5",
        "gear-dynamics classify",
        "ros2 run gear_dynamics_ros analysis_node",
        ".venv/bin/python -m pytest tests/solver/test_stepper.py -k no_such_test",
        "```",
        "```bash",
        "ros2 run gear_dynamics_ros sim_node   " + ROS_MARK,
        "```",
    ])
    found = commands(page, text)
    verdicts = [check_command(c, [d for d in found if d.block == c.block]) for c in found]
    assert all(verdicts), list(zip([c.text for c in found], verdicts))
    assert "unrecognized arguments: --no-such-flag" in verdicts[0][0]
    assert "config/missing.yaml" in verdicts[1][0]
    assert "'xii'" in verdicts[2][0] and "xi:=5" in verdicts[3][0]
    assert "PATH" in verdicts[4][0] and ROS_MARK in verdicts[5][0]
    assert "no_such_test" in verdicts[6][0] and "no .venv/bin/sim_node" in verdicts[7][0]
