"""Run a benchmark and write its output, with the date and commit, into bench/README.md.

Run: .venv/bin/python bench/update_readme.py NAME [--from FILE] [-- BENCH_ARGS ...]

NAME is a benchmark of this folder without ``.py`` (``bench_solver``, ``bench_sweep``, ...).
The benchmark runs with BENCH_ARGS (or its defaults), its standard output is kept as it
prints it (markdown tables as tables, anything else as a text block), and the block
between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` in bench/README.md is replaced by
it, headed by the date, ``git rev-parse --short HEAD`` (with a note when the package has
uncommitted changes), the processor and the command. ``--from FILE`` takes a saved output
of the benchmark instead of running it (the date is then the file's modification date).
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "bench" / "README.md"


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=False).stdout.strip()


def processor() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown processor"


def to_markdown(output: str) -> str:
    """The benchmark's output as markdown: its tables kept, other lines as a list; no table: one text block."""
    lines = [line.rstrip() for line in output.strip().splitlines()]
    if not any(line.startswith("|") for line in lines):
        return "```text\n" + "\n".join(lines) + "\n```"
    parts: list[str] = []
    previous = ""
    for line in lines:
        if not line:
            previous = ""
            continue
        kind = "table" if line.startswith("|") else "text"
        if kind != previous and parts:
            parts.append("")
        if kind == "table":
            parts.append(line)
        else:
            parts.append("- " + line.lstrip("# ").strip())
        previous = kind
    return "\n".join(parts)


def block(name: str, output: str, command: str, when: datetime.date) -> str:
    commit = git("rev-parse", "--short", "HEAD") or "unknown commit"
    # this file's own output is not a change to what was measured: several benchmarks are updated in a row
    dirty = git("status", "--porcelain", "--", "gear_dynamics_ros", "bench", "config", ":!bench/README.md")
    note = " plus uncommitted changes" if dirty else ""
    head = (f"Measured {when.isoformat()} at commit {commit}{note}, {processor()}, {os.cpu_count()} cores, "
            f"with `{command}`:")
    return f"{head}\n\n{to_markdown(output)}\n"


def replace(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- {re.escape(name)}:begin -->\n).*?(<!-- {re.escape(name)}:end -->)", re.DOTALL)
    if not pattern.search(text):
        raise SystemExit(f"update_readme: bench/README.md has no <!-- {name}:begin --> ... <!-- {name}:end --> "
                         "markers; add them where the table belongs")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", help="benchmark, e.g. bench_solver")
    parser.add_argument("--from", dest="source", metavar="FILE", help="a saved output instead of a run")
    parser.add_argument("bench_args", nargs=argparse.REMAINDER, help="arguments for the benchmark (after --)")
    args = parser.parse_args()
    script = ROOT / "bench" / f"{args.name}.py"
    if not script.is_file():
        known = sorted(p.stem for p in (ROOT / "bench").glob("bench_*.py"))
        raise SystemExit(f"update_readme: no benchmark {args.name!r}; known: {', '.join(known)}")
    bench_args = args.bench_args[1:] if args.bench_args[:1] == ["--"] else args.bench_args
    command = shlex.join([".venv/bin/python", f"bench/{args.name}.py", *bench_args])
    if args.source:
        source = Path(args.source)
        output = source.read_text()
        when = datetime.date.fromtimestamp(source.stat().st_mtime)
    else:
        lines = []
        with subprocess.Popen([sys.executable, str(script), *bench_args], cwd=ROOT, stdout=subprocess.PIPE,
                              text=True) as run:
            for line in run.stdout:  # shown as it comes, since a benchmark runs for minutes
                print(line, end="", flush=True)
                lines.append(line)
        if run.returncode != 0:
            print(f"update_readme: {command} exited {run.returncode}; bench/README.md left as it was",
                  file=sys.stderr)
            return run.returncode
        output = "".join(lines)
        when = datetime.date.today()
    README.write_text(replace(README.read_text(), args.name, block(args.name, output, command, when)))
    print(f"bench/README.md: {args.name} updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
