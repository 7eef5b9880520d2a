"""Summarise docs/data/*.npz into the tables of docs/paper-reproduction.md (markdown on stdout)."""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"


def bands(values: np.ndarray, motion: np.ndarray) -> list[tuple[float, float, str]]:
    """Runs of equal class along the sweep: (first value, last value, class)."""
    out: list[tuple[float, float, str]] = []
    for v, m in zip(values, motion):
        if out and out[-1][2] == m:
            out[-1] = (out[-1][0], v, m)
        else:
            out.append((v, v, str(m)))
    return out


def describe(path: Path, branch: str | None = None) -> str:
    d = np.load(path)
    values, motion = d["values"], d["motion"]
    if branch is not None and "branch" in d:
        keep = d["branch"] == branch
        values, motion = values[keep], motion[keep]
        order = np.argsort(values)
        values, motion = values[order], motion[order]
    parts = [f"{a:.4g}-{b:.4g} {m}" if a != b else f"{a:.4g} {m}" for a, b, m in bands(values, motion)]
    return "; ".join(parts)


def main() -> None:
    print("| data | bands along the sweep (value range: class) |")
    print("|---|---|")
    fig3 = DATA / "fig03_xi.npz"
    if fig3.exists():
        print(f"| Fig. 3 up | {describe(fig3, 'up')} |")
        print(f"| Fig. 3 down | {describe(fig3, 'down')} |")
    for path in sorted(glob.glob(str(DATA / "fig1*.npz")) + glob.glob(str(DATA / "unk_*.npz"))):
        print(f"| {Path(path).stem} | {describe(Path(path))} |")
    print()
    print("| xi | class | period | Lyapunov (per mesh period) | 0-1 K | distinct points |")
    print("|---|---|---|---|---|---|")
    for path in sorted(glob.glob(str(DATA / "classify_xi_*.json")), key=lambda p: float(Path(p).stem.split("_")[-1])):
        r = json.loads(Path(path).read_text())
        print(f"| {r['xi']:g} | {r['label']} | {r['period']} | {r['lyapunov']:.4f} | {r['zero_one_k']:.2f} | "
              f"{r['distinct_points']} |")


if __name__ == "__main__":
    main()
