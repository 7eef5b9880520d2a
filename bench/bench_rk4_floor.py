"""How fast can numba integrate this train at all? A floor for the real-time factor.

Run: .venv/bin/python bench/bench_rk4_floor.py [--seconds 1.0] [--repeats 9]

The real-time-factor target (15 at 51.2 kHz, error <= 1e-4) leaves a budget per RK4 step: at
3 steps per sample (the default step, the largest that meets 1e-4) that is 1 / (15 * 51200 * 3)
= 434 ns for everything. This script measures how much of that budget plain RK4 alone takes in
numba, written as lean as this author could for the structure: planets of all stages as one
array of lanes, each lane with its stage's sun and carrier broadcast, the excitation from the
rotated stage phases, g(x) evaluated in the right-hand side (plain RK4, second order at the
kinks), and the per-sample output of all mesh displacements and velocities. It does no contact
handling, so its error at the default step is far above 1e-4; it is a lower bound on what a
kernel at that step costs, not a solver.

Before timing, it must reproduce the package's own plain RK4 (contact_method: plain) on the
paper train to round-off, over the samples before the first Poincare event (where the package
cuts a step and this kernel does not); then it is timed alternately with the package's
located kernel (the default) and plain kernel, best and median of --repeats rounds.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numba as nb
import numpy as np

from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.solver import kernel
from gear_dynamics_ros.solver.stepper import MeshStepper

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "paper.yaml"
SAMPLE_RATE = 51200.0

_fast = nb.njit(nogil=True, fastmath={"contract", "arcp"})
_inline = nb.njit(nogil=True, inline="always", fastmath={"contract", "arcp"})


@_inline
def _excite(c, s, lane_stage, om, km_s, km_r, kc_s, kc_r, ks_s, ks_r, pc_s, pc_r, ps_s, ps_r,
            k_s, k_r, e_s, e_r, ed_s, ed_r):
    """kappa, ebar and debar/dtau of every lane's sun and ring mesh from the stage phases' cos, sin."""
    for i in range(lane_stage.shape[0]):
        n = lane_stage[i]
        cn, sn, wn = c[n], s[n], om[n]
        k_s[i] = km_s[i] + kc_s[i] * cn - ks_s[i] * sn
        k_r[i] = km_r[i] + kc_r[i] * cn - ks_r[i] * sn
        e_s[i] = pc_s[i] * sn + ps_s[i] * cn
        e_r[i] = pc_r[i] * sn + ps_r[i] * cn
        ed_s[i] = wn * (pc_s[i] * cn - ps_s[i] * sn)
        ed_r[i] = wn * (pc_r[i] * cn - ps_r[i] * sn)


@_inline
def _rhs(y, a, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, z_s, z_r, shaft, shaft_d, b,
         k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c):
    """Accelerations a of state y = [u planets (nl), u suns (nst), u carriers (nst), then the same for v]."""
    nb_ = nl + 2 * nst
    for i in range(nl):
        n = lane_stage[i]
        us, uc = y[nl + n], y[nl + nst + n]
        vs, vc = y[nb_ + nl + n], y[nb_ + nl + nst + n]
        up, vp = y[i], y[nb_ + i]
        xs = us - up - uc - e_s[i]
        xr = up - uc - e_r[i]
        gs = xs - min(max(xs, -b), b)
        gr = xr - min(max(xr, -b), b)
        fs = k_s[i] * gs + z_s[i] * (vs - vp - vc - ed_s[i])
        fr = k_r[i] * gr + z_r[i] * (vp - vc - ed_r[i])
        a[i] = acc0[i] + minv[i] * (fs - fr)
        f_s[i] = fs
        f_c[i] = fs + fr
    for n in range(nst):
        ss = 0.0
        sc = 0.0
        for i in range(lane_first[n], lane_first[n] + lane_count[n]):
            ss += f_s[i]
            sc += f_c[i]
        a[nl + n] = acc0[nl + n] - minv[nl + n] * ss
        a[nl + nst + n] = acc0[nl + nst + n] + minv[nl + nst + n] * sc
    for n in range(nst - 1):  # shaft: carrier n to sun n + 1
        f = shaft[n] * (y[nl + nst + n] - y[nl + n + 1]) + shaft_d[n] * (y[nb_ + nl + nst + n] - y[nb_ + nl + n + 1])
        a[nl + nst + n] -= minv[nl + nst + n] * f
        a[nl + n + 1] += minv[nl + n + 1] * f


@_fast
def floor_advance(n_samples, sub_steps, dtau_sample, y, c, s, om, lane_stage, lane_first, lane_count, minv, acc0,
                  km_s, km_r, kc_s, kc_r, ks_s, ks_r, pc_s, pc_r, ps_s, ps_r, z_s, z_r, shaft, shaft_d, b,
                  out_sun, out_ring, out_shaft, work):
    """Plain RK4, sub_steps per sample; per sample the mesh displacements and velocities, in lane order
    (out_sun, out_ring: [sample, 0 or 1 (x or xdot), lane]) and the shafts'."""
    nl = lane_stage.shape[0]
    nst = c.shape[0]
    h = dtau_sample / sub_steps
    hh, h6 = 0.5 * h, h / 6.0
    k1, k2, k3, k4, yt, vst = work[0], work[1], work[2], work[3], work[4], work[13]
    k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c = work[5], work[6], work[7], work[8], work[9], work[10], work[11], work[12]
    rc = np.empty(nst)
    rs = np.empty(nst)
    cm = np.empty(nst)
    sm = np.empty(nst)
    ce = np.empty(nst)
    se = np.empty(nst)
    for n in range(nst):
        rc[n] = math.cos(0.5 * om[n] * h)
        rs[n] = math.sin(0.5 * om[n] * h)
    nb_ = nl + 2 * nst
    for k in range(n_samples):
        for _ in range(sub_steps):
            for n in range(nst):
                cm[n] = c[n] * rc[n] - s[n] * rs[n]
                sm[n] = s[n] * rc[n] + c[n] * rs[n]
                ce[n] = cm[n] * rc[n] - sm[n] * rs[n]
                se[n] = sm[n] * rc[n] + cm[n] * rs[n]
            _excite(c, s, lane_stage, om, km_s, km_r, kc_s, kc_r, ks_s, ks_r, pc_s, pc_r, ps_s, ps_r,
                    k_s, k_r, e_s, e_r, ed_s, ed_r)
            _rhs(y, k1, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, z_s, z_r, shaft, shaft_d, b,
                 k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c)
            for j in range(nb_):
                yt[j] = y[j] + hh * y[nb_ + j]
                yt[nb_ + j] = y[nb_ + j] + hh * k1[j]
            _excite(cm, sm, lane_stage, om, km_s, km_r, kc_s, kc_r, ks_s, ks_r, pc_s, pc_r, ps_s, ps_r,
                    k_s, k_r, e_s, e_r, ed_s, ed_r)
            _rhs(yt, k2, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, z_s, z_r, shaft, shaft_d, b,
                 k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c)
            for j in range(nb_):
                vst[j] = yt[nb_ + j]  # stage-2 velocity, kept for the final sum
                yt[j] = y[j] + hh * vst[j]
                yt[nb_ + j] = y[nb_ + j] + hh * k2[j]
            _rhs(yt, k3, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, z_s, z_r, shaft, shaft_d, b,
                 k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c)
            for j in range(nb_):
                vst[nb_ + j] = yt[nb_ + j]  # stage-3 velocity
                yt[j] = y[j] + h * yt[nb_ + j]
                yt[nb_ + j] = y[nb_ + j] + h * k3[j]
            _excite(ce, se, lane_stage, om, km_s, km_r, kc_s, kc_r, ks_s, ks_r, pc_s, pc_r, ps_s, ps_r,
                    k_s, k_r, e_s, e_r, ed_s, ed_r)
            _rhs(yt, k4, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, z_s, z_r, shaft, shaft_d, b,
                 k_s, k_r, e_s, e_r, ed_s, ed_r, f_s, f_c)
            for j in range(nb_):
                v0 = y[nb_ + j]
                y[j] += h6 * (v0 + 2.0 * vst[j] + 2.0 * vst[nb_ + j] + yt[nb_ + j])
                y[nb_ + j] = v0 + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            for n in range(nst):
                c[n] = ce[n]
                s[n] = se[n]
        # the sample: ebar at the end of the last step is in e_s, e_r (ce, se)
        for i in range(nl):
            n = lane_stage[i]
            us, uc = y[nl + n], y[nl + nst + n]
            vs, vc = y[nb_ + nl + n], y[nb_ + nl + nst + n]
            out_sun[k, 0, i] = us - y[i] - uc - e_s[i]
            out_sun[k, 1, i] = vs - y[nb_ + i] - vc - ed_s[i]
            out_ring[k, 0, i] = y[i] - uc - e_r[i]
            out_ring[k, 1, i] = y[nb_ + i] - vc - ed_r[i]
        for n in range(nst - 1):
            out_shaft[k, 0, n] = y[nl + nst + n] - y[nl + n + 1]
            out_shaft[k, 1, n] = y[nb_ + nl + nst + n] - y[nb_ + nl + n + 1]


class FloorRK4:
    """The stepper's train and initial state, rearranged into lanes for floor_advance."""

    def __init__(self, st: MeshStepper, lane_multiple: int = 1):
        planets = st._planets
        nst = planets.shape[0]
        # each stage's lanes may be padded to a multiple of lane_multiple; a padding lane has no stiffness,
        # damping, excitation or mass, so it stays at rest and nothing reads it. Padding to 4 (AVX2's width)
        # was not faster here: 489 against 424-438 ns per step in runs minutes apart
        lanes = -(-planets // lane_multiple) * lane_multiple
        self.nl = nl = int(lanes.sum())
        self.lane_stage = np.repeat(np.arange(nst), lanes).astype(np.int64)
        self.lane_first = np.concatenate([[0], np.cumsum(lanes)[:-1]]).astype(np.int64)
        self.lane_count = planets.astype(np.int64)  # the real lanes of stage n: lane_first[n] + 0 .. planets[n]-1
        self.real_lane = np.concatenate([self.lane_first[n] + np.arange(planets[n]) for n in range(nst)])
        # per real lane (in lane order): the kernel's body index of its planet, and its meshes
        planet_body = np.concatenate([st._body_offset[n] + 1 + np.arange(planets[n]) for n in range(nst)])
        self.sun_mesh = np.concatenate([st._mesh_offset[n] + np.arange(planets[n]) for n in range(nst)])
        self.ring_mesh = self.sun_mesh + np.repeat(planets, planets)
        # state order: planet lanes, then suns, then carriers; -1 marks a padding lane
        self.order = np.full(nl + 2 * nst, -1, dtype=np.int64)
        self.order[self.real_lane] = planet_body
        self.order[nl:nl + nst] = st._body_offset
        self.order[nl + nst:] = st._body_offset + planets + 1
        real = self.order >= 0

        def lane_values(values: np.ndarray, meshes: np.ndarray) -> np.ndarray:
            out = np.zeros(nl)
            out[self.real_lane] = values[meshes]
            return out

        m = st._mesh
        self.coeffs = [lane_values(m[:, col], idx) for col in (kernel.KM, kernel.KRE, kernel.KIM, kernel.PRE, kernel.PIM)
                       for idx in (self.sun_mesh, self.ring_mesh)]  # km_s, km_r, kc_s, kc_r, ..., ps_s, ps_r
        self.zeta = (lane_values(m[:, kernel.ZETA], self.sun_mesh), lane_values(m[:, kernel.ZETA], self.ring_mesh))
        self.minv = np.where(real, st._minv[np.where(real, self.order, 0)], 0.0)
        self.acc0 = np.where(real, st._acc0[np.where(real, self.order, 0)], 0.0)
        self.shaft = np.ascontiguousarray(st._shaft[:, 0])
        self.shaft_damping = np.ascontiguousarray(st._shaft[:, 1])
        self.om = st._omega.copy()
        self.b = float(st.backlash)
        self.dtau_sample = st.dtau_sample
        self.sub_steps = st.sub_steps
        self.num_meshes = st._num_meshes
        self.nc = st.train.num_coordinates
        self.work = np.zeros((14, 2 * (nl + 2 * nst)))
        self.reset(st)

    def reset(self, st: MeshStepper) -> None:
        st.reset()
        real = self.order >= 0
        pick = np.where(real, self.order, 0)
        self.y = np.concatenate([np.where(real, st.u[pick], 0.0), np.where(real, st.v[pick], 0.0)])
        self.c = st._c.copy()
        self.s = st._s.copy()

    def advance(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        nst = self.c.shape[0]
        out_sun = np.empty((n_samples, 2, self.nl))
        out_ring = np.empty((n_samples, 2, self.nl))
        out_shaft = np.empty((n_samples, 2, max(nst - 1, 0)))
        floor_advance(n_samples, self.sub_steps, self.dtau_sample, self.y, self.c, self.s, self.om, self.lane_stage,
                      self.lane_first, self.lane_count, self.minv, self.acc0, *self.coeffs, *self.zeta, self.shaft,
                      self.shaft_damping, self.b, out_sun, out_ring, out_shaft, self.work)
        x = np.empty((n_samples, 2, self.nc))
        x[:, :, self.sun_mesh] = out_sun[:, :, self.real_lane]
        x[:, :, self.ring_mesh] = out_ring[:, :, self.real_lane]
        x[:, :, self.num_meshes:] = out_shaft
        return x[:, 0], x[:, 1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated span of each timed run, s")
    parser.add_argument("--repeats", type=int, default=9, help="rounds (best and median shown)")
    args = parser.parse_args()
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

    plain = MeshStepper(load_parameters([PAPER], ["contact_method=plain"]), SAMPLE_RATE)
    located = MeshStepper(load_parameters([PAPER]), SAMPLE_RATE)
    floor = FloorRK4(plain)

    # the same computation as the package's plain RK4, to round-off, up to the first Poincare event (the
    # package cuts a step there; the floor kernel does not look for events)
    n_check = int(2.0 * math.pi / plain._omega[0] / plain.dtau_sample)
    plain.reset()
    ref = plain.advance(n_check)
    floor.reset(plain)
    x, xd = floor.advance(n_check)
    dx = max(float(np.max(np.abs(x - ref.x))), float(np.max(np.abs(xd - ref.xdot))))
    scale = float(np.max(np.abs(ref.x)))
    print(f"floor RK4 against the package's plain RK4 over the {n_check} samples ({n_check * plain.sub_steps} steps)"
          f" before the first Poincare event: max difference {dx:.2e} (max |x| {scale:.2f})")
    if not dx <= 1e-9:
        raise SystemExit("the floor kernel does not reproduce the package's plain RK4: not timing it")

    n = int(round(args.seconds * SAMPLE_RATE))
    located.advance(2)
    runs = {
        "package, located (default)": (lambda: located.reset(), lambda: located.advance(n), located.sub_steps),
        "package, plain RK4": (lambda: plain.reset(), lambda: plain.advance(n), plain.sub_steps),
        "floor: plain RK4, lanes": (lambda: floor.reset(plain), lambda: floor.advance(n), floor.sub_steps),
    }
    walls = {name: [] for name in runs}
    for _ in range(args.repeats):
        for name, (prepare, go, _) in runs.items():
            prepare()
            start = time.perf_counter()
            go()
            walls[name].append(time.perf_counter() - start)
    budget = 1e9 / (15.0 * SAMPLE_RATE * located.sub_steps)
    print(f"{n} samples at {SAMPLE_RATE:.0f} Hz, {located.sub_steps} RK4 steps per sample (h = {located.step:.4f});"
          f" the target's budget: {budget:.0f} ns per step")
    print("| kernel | real-time factor, best / median | ns per nominal step, best | share of the budget |")
    print("|---|---|---|---|")
    for name, (_, _, sub) in runs.items():
        w = np.array(walls[name])
        per_step = w.min() / (n * sub) * 1e9
        print(f"| {name} | {args.seconds / w.min():.2f} / {args.seconds / np.median(w):.2f} | {per_step:.0f} |"
              f" {per_step / budget:.2f} |")


if __name__ == "__main__":
    main()
