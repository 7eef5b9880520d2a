"""The kernel modules compiled for a train's structure (planets per stage).

:mod:`.kernel` (and :mod:`.batch_kernel`, many trains at once) is compiled for the shipped presets'
structure, (3, 4) planets; setup and build compile kernel.py (see :mod:`.warmup`). Any other
structure gets a copy of the module with its own ``PLANETS`` line, written once into ``generated/``
next to this file (or, where the install is read-only, into the user's cache directory) and compiled
on first use; numba caches the compiled code next to the copy, so later runs load it. The first
compile's cost is logged.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

from . import kernel

LOG = logging.getLogger("gear_dynamics_ros.solver")
_PLANETS_LINE = re.compile(r"^PLANETS = \(.*\)$", re.MULTILINE)
_loaded: dict[tuple[str, tuple[int, ...]], ModuleType] = {}
_known_compiled: set[str] = set()  # module files whose cache was found (checked once per process)


def kernel_for(planets) -> ModuleType:
    """The kernel module for a train with these planets per stage (loaded once per process)."""
    return _module_for(kernel, planets)


def batch_kernel_for(planets) -> ModuleType:
    """The batch kernel module (many trains in one call) for trains with these planets per stage."""
    from . import batch_kernel  # imported where a batch is used, not by every stepper

    return _module_for(batch_kernel, planets)


@contextlib.contextmanager
def lanes_vectorised():
    """numba's superword-level (SLP) vectoriser on for the compiles inside; numba leaves it off by default.
    The batch kernel's loops over its four lanes are unrolled whole, and straight-line code only that
    vectoriser packs into AVX2 vectors: without it the lanes run one after another. It does not reorder
    arithmetic, so every lane still rounds as the scalar kernel does."""
    from numba.core import config

    saved = config.SLP_VECTORIZE
    config.SLP_VECTORIZE = 1
    try:
        yield
    finally:
        config.SLP_VECTORIZE = saved


def _module_for(source: ModuleType, planets) -> ModuleType:
    """source itself for its own structure, else its copy for these planets (loaded once per process)."""
    planets = tuple(int(p) for p in planets)
    if planets == source.PLANETS:
        return source
    key = (source.__name__, planets)
    if key not in _loaded:
        _loaded[key] = _load(source, planets, _write_copy(source, planets))
    return _loaded[key]


def generated_directory() -> Path:
    """Where copies for other structures go: next to the package if it is writable, else the user's cache."""
    here = Path(__file__).resolve().parent / "generated"
    try:
        here.mkdir(exist_ok=True)
        if os.access(here, os.W_OK):
            return here
    except OSError:
        pass
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base / "gear_dynamics_ros" / "kernels"
    path.mkdir(parents=True, exist_ok=True)
    return path


def module_name(planets: tuple[int, ...], stem: str = "kernel") -> str:
    return f"{stem}_" + "_".join(str(p) for p in planets)


def is_compiled(module: ModuleType) -> bool:
    """Whether numba's cache holds this module's kernel (its index file exists)."""
    source = Path(module.__file__)
    pattern = f"{source.stem}.advance-*.nbi"
    if any((source.parent / "__pycache__").glob(pattern)):
        return True
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    return bool(cache_dir) and any(Path(cache_dir).rglob(pattern))


def first_compile_note(module: ModuleType) -> float | None:
    """If the module's kernel is not compiled yet: log that it compiles now, and return the start time to
    hand to :func:`log_first_compile` after the first call; None if it is cached."""
    if module.__file__ in _known_compiled:
        return None
    _known_compiled.add(module.__file__)
    if is_compiled(module):
        return None
    LOG.warning("compiling the solver kernel for %s planets per stage once (about a minute or two); later runs "
                "load it from the cache next to %s", module.PLANETS, module.__file__)
    return time.perf_counter()


def log_first_compile(module: ModuleType, started: float) -> None:
    LOG.warning("solver kernel for %s planets per stage compiled in %.1f s", module.PLANETS,
                time.perf_counter() - started)


def _stem(source: ModuleType) -> str:
    return Path(source.__file__).stem


def _write_copy(source: ModuleType, planets: tuple[int, ...]) -> Path:
    """The source module's file with this structure's PLANETS line; rewritten only when its text differs
    (numba's cache is keyed on the file's modification time)."""
    line = f"PLANETS = {planets!r}"
    text, count = _PLANETS_LINE.subn(line, Path(source.__file__).read_text(), count=1)
    if count != 1:
        raise RuntimeError(f"{source.__file__}: no 'PLANETS = (...)' line to specialise")
    path = generated_directory() / f"{module_name(planets, _stem(source))}.py"
    if path.exists() and path.read_text() == text:
        return path
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)  # atomic: a process loading it at the same time sees the old or the new text
    return path


def _load(source: ModuleType, planets: tuple[int, ...], path: Path) -> ModuleType:
    name = f"gear_dynamics_ros.solver.generated.{module_name(planets, _stem(source))}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
