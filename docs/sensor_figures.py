"""Figures of the virtual sensor: planet-pass sidebands and a sun tooth fault.

Run: .venv/bin/python docs/sensor_figures.py   (writes docs/figures/sensor_*.png, prints the numbers)
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.sensor.accelerometer import AccelerometerSpec
from gear_dynamics_ros.sensor.chain import SensorChain
from gear_dynamics_ros.solver.stepper import MeshStepper

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
FS = 51200.0


def accelerometer(sets: list[str], seconds: float = 1.0, snr: float = 40.0):
    st = MeshStepper(load_parameters([ROOT / "config" / "paper.yaml"], ["xi=0.12", *sets]))
    st.advance_periods(800)
    chain = SensorChain(st, AccelerometerSpec(snr_db=snr))
    out = chain.process(st.advance(round(seconds * FS)))
    return st, out, chain


def sidebands() -> None:
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, phasing in zip(axes, ("sequential", "in_phase")):
        st, out, _ = accelerometer([f"planet_phasing={phasing}"])
        a = out.acceleration[:, 0]
        spec = np.abs(np.fft.rfft(a * np.hanning(len(a)))) ** 2
        f = np.fft.rfftfreq(len(a), 1 / FS)
        f_m = st.omega_m * st.train.w_d / (2 * math.pi)
        f_c = f_m / 64
        orders = f / f_c
        keep = (orders > 54) & (orders < 74)
        ax.semilogy(orders[keep], spec[keep], lw=0.8)
        rule = [n for n in range(55, 74) if (n - (0 if phasing == "sequential" else 64)) % 3 == 0]
        for n in rule:
            ax.axvline(n, color="r", lw=0.5, ls=":")
        ax.axvline(64, color="k", lw=0.8)
        ax.set_ylabel("PSD (stage-1 accelerometer)")
        ax.set_title(f"{phasing} planets: lines predicted at orders {rule[0]}, {rule[1]}, ... (red); "
                     f"mesh order 64 (black)", fontsize=9)
        print(phasing, "strongest orders:", sorted(range(58, 71), key=lambda n: -spec[np.argmin(abs(orders - n))])[:4])
    axes[-1].set_xlabel("order of the carrier frequency (f / f_c), f_c = f_m / Z_r = 89.2 Hz")
    fig.tight_layout()
    fig.savefig(FIG / "sensor_sidebands.png", dpi=120)
    plt.close(fig)


def sun_fault() -> None:
    severities = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    kurt, side = [], []
    for sev in severities:
        _, out, chain = accelerometer(["fault_gear=sun", "fault_tooth=3", f"fault_severity={sev}", "fault_error=1.0"],
                                      seconds=0.5)
        ind = chain.indicators()
        kurt.append(ind["kurtosis"])
        side.append(ind["sideband_ratio"])
        if sev in (0.0, 0.5):
            last = out
            if sev == 0.0:
                healthy = out
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6))
    n = int(0.02 * FS)
    a1.plot(healthy.t[:n] - healthy.t[0], healthy.acceleration[:n, 0], lw=0.6, label="healthy")
    a1.plot(last.t[:n] - last.t[0], last.acceleration[:n, 0], lw=0.6, label="sun tooth fault, severity 0.5")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("stage-1 accelerometer (m/s^2)")
    a1.legend(fontsize=8)
    a1.set_title("impacts every 1 / (N f_m / Z_s) = 0.82 ms on average (N = 3 planets, Z_s = 14)", fontsize=9)
    a2.plot(severities, kurt, "o-", label="kurtosis")
    a2.set_xlabel("fault severity (stiffness reduction at the tooth's engagement)")
    a2.set_ylabel("kurtosis")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "sensor_sun_fault.png", dpi=120)
    plt.close(fig)
    print("severity", severities)
    print("kurtosis", [round(k, 3) for k in kurt])
    print("sideband ratio", [round(s, 3) for s in side])


if __name__ == "__main__":
    sidebands()
    sun_fault()
