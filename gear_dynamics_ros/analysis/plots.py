"""Figures (matplotlib, no screen needed): bifurcation diagrams, the paper's four panels, regime maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

MOTION_COLOURS = {"period": "tab:blue", "quasi-periodic": "tab:green", "chaotic": "tab:red"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def power_spectrum(x: np.ndarray, sample_interval: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch power spectral density (Hann window, half overlap, segments of at most 4096 samples),
    frequency in 1/unit of sample_interval."""
    from .rolling import welch_psd

    f, p = welch_psd(x, 1.0 / sample_interval, 4096, 0.5)
    return f, p[:, 0]


def bifurcation_plot(path: str | Path, values: np.ndarray, poincare: np.ndarray, lyapunov: np.ndarray,
                     motion: np.ndarray, name: str, channel: str, title: str = "",
                     branch: np.ndarray | None = None) -> None:
    """Poincare values against the parameter, coloured by class; one panel per sweep direction."""
    plt = _pyplot()
    branch = np.full(len(values), "up") if branch is None else np.asarray(branch)
    names = list(dict.fromkeys(branch.tolist()))
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(8, 3.2 * len(names) + 2), sharex=True,
                             gridspec_kw={"height_ratios": [3] * len(names) + [1.2]})
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in MOTION_COLOURS.items()]
    for ax, b in zip(axes[:-1], names):
        for v, pts, label in zip(values[branch == b], poincare[branch == b], motion[branch == b]):
            kind = "period" if str(label).startswith("period") else str(label)
            ax.scatter(np.full(len(pts), v), pts, s=0.8, color=MOTION_COLOURS.get(kind, "k"), linewidths=0)
        ax.set_ylabel(f"Poincare {channel}")
        ax.set_title(f"{title or 'bifurcation in ' + name}" + (f" - sweep {b}" if len(names) > 1 else ""), fontsize=10)
        ax.legend(handles=handles, loc="best", fontsize=8)
    axl = axes[-1]
    for b, style in zip(names, ("k.-", "m.--")):
        keep = branch == b
        order = np.argsort(values[keep])
        axl.plot(values[keep][order], lyapunov[keep][order], style, ms=3, lw=0.8, label=b)
    axl.axhline(0.0, color="0.6", lw=0.8)
    axl.set_ylabel("largest Lyapunov\n(per mesh period)")
    axl.set_xlabel(name)
    if len(names) > 1:
        axl.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def four_panel_figure(path: str | Path, tau: np.ndarray, x: np.ndarray, xdot: np.ndarray, px: np.ndarray,
                      pxdot: np.ndarray, omega_m: float, channel: str, title: str) -> None:
    """Time history, phase trajectory, Poincare map and power spectrum (the paper's Figs. 4-9)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
    n_hist = min(len(tau), int(20 * 2 * np.pi / omega_m / (tau[1] - tau[0])) + 1)
    axes[0, 0].plot(tau[-n_hist:], x[-n_hist:], lw=0.7)
    axes[0, 0].set_xlabel("tau")
    axes[0, 0].set_ylabel(channel)
    axes[0, 0].set_title("time history (last 20 mesh periods)")
    axes[0, 1].plot(x, xdot, lw=0.3)
    axes[0, 1].set_xlabel(channel)
    axes[0, 1].set_ylabel(f"d{channel}/dtau")
    axes[0, 1].set_title("phase trajectory")
    axes[1, 0].plot(px, pxdot, ".", ms=2)
    axes[1, 0].set_xlabel(channel)
    axes[1, 0].set_ylabel(f"d{channel}/dtau")
    axes[1, 0].set_title(f"Poincare map ({len(px)} points)")
    f, p = power_spectrum(x, tau[1] - tau[0])
    axes[1, 1].semilogy(f * 2 * np.pi / omega_m, p, lw=0.7)
    axes[1, 1].set_xlim(0, 4)
    axes[1, 1].set_xlabel("frequency / stage-1 mesh frequency")
    axes[1, 1].set_ylabel("power spectral density")
    axes[1, 1].set_title("power spectrum")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def regime_map_plot(path: str | Path, xv: np.ndarray, yv: np.ndarray, codes: np.ndarray, lyap: np.ndarray,
                    xname: str, yname: str, labels: list[str]) -> None:
    plt = _pyplot()
    from matplotlib.colors import ListedColormap

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5))
    # one colour per label: periods in shades of blue, quasi-periodic green, chaotic red
    periods = [lbl for lbl in labels if lbl.startswith("period")]
    blues = plt.get_cmap("Blues")
    colours = []
    for lbl in labels:
        if lbl.startswith("period"):
            colours.append(blues(0.35 + 0.6 * periods.index(lbl) / max(1, len(periods) - 1)))
        else:
            colours.append(MOTION_COLOURS.get(lbl, "0.5"))
    cmap = ListedColormap(colours or ["0.5"])
    extent = [xv[0], xv[-1], yv[0], yv[-1]]
    im = a.imshow(codes, origin="lower", aspect="auto", extent=extent, cmap=cmap, vmin=-0.5,
                  vmax=len(labels) - 0.5, interpolation="nearest")
    cb = fig.colorbar(im, ax=a, ticks=range(len(labels)))
    cb.ax.set_yticklabels(labels)
    a.set_xlabel(xname)
    a.set_ylabel(yname)
    a.set_title("motion class")
    lim = np.nanmax(np.abs(lyap)) if np.isfinite(lyap).any() else 1.0
    im2 = b.imshow(lyap, origin="lower", aspect="auto", extent=extent, cmap="coolwarm", vmin=-lim, vmax=lim,
                   interpolation="nearest")
    fig.colorbar(im2, ax=b, label="largest Lyapunov exponent (per mesh period)")
    b.set_xlabel(xname)
    b.set_ylabel(yname)
    b.set_title("largest Lyapunov exponent")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
