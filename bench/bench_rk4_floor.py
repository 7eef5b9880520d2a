"""How fast can numba integrate this train at all? A floor for the real-time factor.

Run: .venv/bin/python bench/bench_rk4_floor.py [--seconds 1.0] [--repeats 9]

The real-time-factor target (15 at 51.2 kHz, error <= 1e-4) leaves a budget per RK4 step: at
3 steps per sample (the default step, the largest that meets 1e-4) that is 1 / (15 * 51200 * 3)
= 434 ns for everything. This script measures how much of that budget RK4 alone takes, in numba
written lean for the structure, each floor with the per-sample output of all mesh displacements
and velocities. Two floors put the planets of all stages in one array of lanes, each lane with
its stage's sun and carrier, and take the excitation from the rotated stage phases in one pass;
the other two are specialised further. Four floors:

- plain RK4 on lanes, g(x) evaluated in the right-hand side without branches (second order at
  the kinks);
- RK4 in frozen contact modes on lanes, as the located scheme steps between contact changes, with
  the frozen-mode force table filled in the excitation pass. The modes stay those of the start,
  so the motion is wrong after the first contact change, but the cost per step is right;
- plain RK4 specialised for the train's structure. The lane floors are general code (index tables,
  runtime trip counts, mesh forces stored to an array and summed per stage in a second loop), so
  they bound how fast RK4 can be only if that generality costs nothing. This one is numba source
  generated for the structure (specialised_source): one block per stage whose planet loop has a
  literal trip count (3 and 4 on the paper train) that LLVM unrolls, the stage's sun and carrier
  in scalars across it and the mesh forces summed in scalars; the state one flat vector (11
  displacements, 11 velocities), the four stage vectors and one scratch vector allocated once per
  call; the excitation of every mesh at the step's start, middle and end in one pass, the stage
  phases rotated and re-seeded from sin/cos every 256 steps; g(x) = x - max(-b, min(b, x)). It is
  the package's plain RK4 to round-off, so it measures the floor rather than arguing it;
- RK4 in frozen contact modes specialised: the same source with the frozen-mode force table
  (K = act kappa, C = K (ebar + off) + zeta debar, filled in the excitation pass, the modes those of
  the start) in place of g(x): the located scheme's arithmetic between contact changes, as lean.

None handles contact changes, so none is a solver; each is a lower bound on what a kernel at the
default step costs. Before timing, each floor's right-hand side must equal the kernel's own at
random states with mixed contact modes, and each run must reproduce the package's own plain RK4
to round-off over the samples before the first Poincare event (where the package cuts a step and
the floors do not): the plain floors on the paper train, the frozen ones at backlash 0, where every
mesh stays in contact and frozen modes are exact. Then they are timed alternately with the
package's located kernel (the default) and plain kernel, best and median of --repeats rounds. The
plain steppers run at the located scheme's 3 steps per sample (their tolerance widened to 0.1:
plain RK4 would take 37 for the preset's 1e-4), so every row is timed at one step.
"""

from __future__ import annotations

import argparse
import math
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
#: the plain steppers' tolerance (dimensionless, x b_c), the widest allowed, so that they keep the step of 3 per
#: sample that the floors are timed at
PLAIN_TOLERANCE = 0.1

_fast = nb.njit(nogil=True, fastmath={"contract", "arcp"})
_inline = nb.njit(nogil=True, inline="always", fastmath={"contract", "arcp"})


# coefficient rows of FloorRK4.coef, per lane: mean stiffness, Re/Im of the stiffness phasor, Re/Im of the
# error phasor, each for the sun mesh (even row) and the ring mesh (odd row)
KM_S, KM_R, KC_S, KC_R, KS_S, KS_R, PC_S, PC_R, PS_S, PS_R = range(10)


@_inline
def _excite(c, s, lane_stage, om, coef, zeta, act, off, kap, e, ed, kk, cc):
    """kappa, ebar and debar/dtau of every lane's sun mesh (row 0) and ring mesh (row 1)."""
    for i in range(lane_stage.shape[0]):
        n = lane_stage[i]
        cn, sn, wn = c[n], s[n], om[n]
        kap[0, i] = coef[KM_S, i] + coef[KC_S, i] * cn - coef[KS_S, i] * sn
        kap[1, i] = coef[KM_R, i] + coef[KC_R, i] * cn - coef[KS_R, i] * sn
        e[0, i] = coef[PC_S, i] * sn + coef[PS_S, i] * cn
        e[1, i] = coef[PC_R, i] * sn + coef[PS_R, i] * cn
        ed[0, i] = wn * (coef[PC_S, i] * cn - coef[PS_S, i] * sn)
        ed[1, i] = wn * (coef[PC_R, i] * cn - coef[PS_R, i] * sn)


@_inline
def _excite_frozen(c, s, lane_stage, om, coef, zeta, act, off, kap, e, ed, kk, cc):
    """_excite, and in the same pass the frozen-mode force table of the package's located scheme:
    force = K (A u) + zeta (A v) - C with K = act kappa, C = K (ebar + off) + zeta debar."""
    for i in range(lane_stage.shape[0]):
        n = lane_stage[i]
        cn, sn, wn = c[n], s[n], om[n]
        for r in range(2):  # sun mesh, ring mesh
            k = coef[KM_S + r, i] + coef[KC_S + r, i] * cn - coef[KS_S + r, i] * sn
            ee = coef[PC_S + r, i] * sn + coef[PS_S + r, i] * cn
            eed = wn * (coef[PC_S + r, i] * cn - coef[PS_S + r, i] * sn)
            e[r, i] = ee
            ed[r, i] = eed
            kk[r, i] = act[r, i] * k
            cc[r, i] = kk[r, i] * (ee + off[r, i]) + zeta[r, i] * eed


@_inline
def _rhs(u, v, a, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed, kk, cc, f):
    """Accelerations a of u = [planet lanes (nl), suns (nst), carriers (nst)], velocities v; g(x) evaluated."""
    for i in range(nl):
        n = lane_stage[i]
        us, uc = u[nl + n], u[nl + nst + n]
        vs, vc = v[nl + n], v[nl + nst + n]
        up, vp = u[i], v[i]
        xs = us - up - uc - e[0, i]
        xr = up - uc - e[1, i]
        # g(x) = x - clip(x, -b, b) without branches: contact changes are too irregular to predict, and
        # with min/max the floor was 17 % slower
        gs = xs - 0.5 * (abs(xs + b) - abs(xs - b))
        gr = xr - 0.5 * (abs(xr + b) - abs(xr - b))
        fs = kap[0, i] * gs + zeta[0, i] * (vs - vp - vc - ed[0, i])
        fr = kap[1, i] * gr + zeta[1, i] * (vp - vc - ed[1, i])
        a[i] = acc0[i] + minv[i] * (fs - fr)
        f[0, i] = fs
        f[1, i] = fs + fr
    _stage_sums(u, v, a, nl, nst, lane_first, lane_count, minv, acc0, shaft, f)


@_inline
def _rhs_frozen(u, v, a, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed, kk, cc,
                f):
    """_rhs with every mesh in a frozen contact mode (no g(x), no branch), as the located scheme steps."""
    for i in range(nl):
        n = lane_stage[i]
        us, uc = u[nl + n], u[nl + nst + n]
        vs, vc = v[nl + n], v[nl + nst + n]
        up, vp = u[i], v[i]
        fs = kk[0, i] * (us - up - uc) + zeta[0, i] * (vs - vp - vc) - cc[0, i]
        fr = kk[1, i] * (up - uc) + zeta[1, i] * (vp - vc) - cc[1, i]
        a[i] = acc0[i] + minv[i] * (fs - fr)
        f[0, i] = fs
        f[1, i] = fs + fr
    _stage_sums(u, v, a, nl, nst, lane_first, lane_count, minv, acc0, shaft, f)


@_inline
def _stage_sums(u, v, a, nl, nst, lane_first, lane_count, minv, acc0, shaft, f):
    """Suns' and carriers' accelerations from the lanes' mesh forces f, and the shafts'."""
    for n in range(nst):
        ss = 0.0
        sc = 0.0
        for i in range(lane_first[n], lane_first[n] + lane_count[n]):
            ss += f[0, i]
            sc += f[1, i]
        a[nl + n] = acc0[nl + n] - minv[nl + n] * ss
        a[nl + nst + n] = acc0[nl + nst + n] + minv[nl + nst + n] * sc
    for n in range(nst - 1):  # shaft: carrier n to sun n + 1
        fsh = shaft[0, n] * (u[nl + nst + n] - u[nl + n + 1]) + shaft[1, n] * (v[nl + nst + n] - v[nl + n + 1])
        a[nl + nst + n] -= minv[nl + nst + n] * fsh
        a[nl + n + 1] += minv[nl + n + 1] * fsh


def _make_floor_advance(excite, rhs):
    """The RK4 loop around one excitation pass and right-hand side (both inlined)."""
    @_fast
    def floor_advance(n_samples, sub_steps, dtau_sample, u, v, c, s, om, lane_stage, lane_first, lane_count, minv,
                      acc0, coef, zeta, act, off, shaft, b, out_lanes, out_shaft, work, lane_work):
        """RK4, sub_steps per sample. Per sample: out_lanes[k] = (x, xdot) of the sun meshes, then of the ring
        meshes, by lane; out_shaft[k] = (x, xdot) of the shafts."""
        nl = lane_stage.shape[0]
        nst = c.shape[0]
        nb_ = u.shape[0]
        h = dtau_sample / sub_steps
        hh, h6 = 0.5 * h, h / 6.0
        a0, a1, a2, a3, tu, v1, v2, v3 = work[0], work[1], work[2], work[3], work[4], work[5], work[6], work[7]
        kap, e, ed, f, kk, cc = lane_work[0], lane_work[1], lane_work[2], lane_work[3], lane_work[4], lane_work[5]
        rc = np.empty(nst)
        rs = np.empty(nst)
        cm = np.empty(nst)
        sm = np.empty(nst)
        ce = np.empty(nst)
        se = np.empty(nst)
        for n in range(nst):
            rc[n] = math.cos(0.5 * om[n] * h)
            rs[n] = math.sin(0.5 * om[n] * h)
        # the start's excitation once; after that, each step's end pass leaves the next start's (as the package
        # reuses it)
        excite(c, s, lane_stage, om, coef, zeta, act, off, kap, e, ed, kk, cc)
        for k in range(n_samples):
            for _ in range(sub_steps):
                for n in range(nst):
                    cm[n] = c[n] * rc[n] - s[n] * rs[n]
                    sm[n] = s[n] * rc[n] + c[n] * rs[n]
                    ce[n] = cm[n] * rc[n] - sm[n] * rs[n]
                    se[n] = sm[n] * rc[n] + cm[n] * rs[n]
                rhs(u, v, a0, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed,
                    kk, cc, f)
                for j in range(nb_):
                    tu[j] = u[j] + hh * v[j]
                    v1[j] = v[j] + hh * a0[j]
                excite(cm, sm, lane_stage, om, coef, zeta, act, off, kap, e, ed, kk, cc)
                rhs(tu, v1, a1, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed,
                    kk, cc, f)
                for j in range(nb_):
                    tu[j] = u[j] + hh * v1[j]
                    v2[j] = v[j] + hh * a1[j]
                rhs(tu, v2, a2, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed,
                    kk, cc, f)
                for j in range(nb_):
                    tu[j] = u[j] + h * v2[j]
                    v3[j] = v[j] + h * a2[j]
                excite(ce, se, lane_stage, om, coef, zeta, act, off, kap, e, ed, kk, cc)
                rhs(tu, v3, a3, nl, nst, lane_stage, lane_first, lane_count, minv, acc0, zeta, shaft, b, kap, e, ed,
                    kk, cc, f)
                for j in range(nb_):
                    u[j] += h6 * (v[j] + 2.0 * v1[j] + 2.0 * v2[j] + v3[j])
                    v[j] += h6 * (a0[j] + 2.0 * a1[j] + 2.0 * a2[j] + a3[j])
                for n in range(nst):
                    c[n] = ce[n]
                    s[n] = se[n]
            # the sample; e, ed hold the excitation at the end of the last step
            for i in range(nl):
                n = lane_stage[i]
                us, uc = u[nl + n], u[nl + nst + n]
                vs, vc = v[nl + n], v[nl + nst + n]
                out_lanes[k, 0, i] = us - u[i] - uc - e[0, i]
                out_lanes[k, 1, i] = vs - v[i] - vc - ed[0, i]
                out_lanes[k, 2, i] = u[i] - uc - e[1, i]
                out_lanes[k, 3, i] = v[i] - vc - ed[1, i]
            for n in range(nst - 1):
                out_shaft[k, 0, n] = u[nl + nst + n] - u[nl + n + 1]
                out_shaft[k, 1, n] = v[nl + nst + n] - v[nl + n + 1]

    return floor_advance


floor_advance_plain = _make_floor_advance(_excite, _rhs)
floor_advance_frozen = _make_floor_advance(_excite_frozen, _rhs_frozen)


class FloorRK4:
    """The stepper's train and initial state, rearranged into lanes for floor_advance."""

    def __init__(self, st: MeshStepper, frozen: bool = False, lane_multiple: int = 1):
        planets = st._planets
        nst = planets.shape[0]
        # each stage's lanes may be padded to a multiple of lane_multiple; a padding lane has no stiffness,
        # damping, excitation or mass, so it stays at rest and nothing reads it. Padding to 4 (AVX2's width)
        # was not faster when tried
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
        self.coef = np.array([lane_values(m[:, col], idx) for col in (kernel.KM, kernel.KRE, kernel.KIM, kernel.PRE,
                                                                      kernel.PIM)
                              for idx in (self.sun_mesh, self.ring_mesh)])  # rows KM_S, KM_R, ..., PS_R
        self.zeta = np.array([lane_values(m[:, kernel.ZETA], idx) for idx in (self.sun_mesh, self.ring_mesh)])
        self.minv = np.where(real, st._minv[np.where(real, self.order, 0)], 0.0)
        self.acc0 = np.where(real, st._acc0[np.where(real, self.order, 0)], 0.0)
        self.shaft = np.ascontiguousarray(st._shaft.T)  # rows: stiffness, damping
        self.om = st._omega.copy()
        self.b = float(st.backlash)
        self.dtau_sample = st.dtau_sample
        self.sub_steps = st.sub_steps
        self.num_meshes = st._num_meshes
        self.nc = st.train.num_coordinates
        self.work = np.zeros((8, nl + 2 * nst))
        self.lane_work = np.zeros((6, 2, nl))
        # frozen: the meshes keep the contact modes of the stepper's state at reset (act 1 in contact, off the
        # flank's bound), so the motion is wrong once a mesh would change contact, but every step costs what
        # a located step's RK4 costs
        self.frozen = frozen
        self._lane_values = lane_values
        self.reset(st)

    def reset(self, st: MeshStepper) -> None:
        st.reset()
        real = self.order >= 0
        pick = np.where(real, self.order, 0)
        self.u = np.where(real, st.u[pick], 0.0)
        self.v = np.where(real, st.v[pick], 0.0)
        self.c = st._c.copy()
        self.s = st._s.copy()
        lv = self._lane_values
        self.act = np.array([lv(st._act, self.sun_mesh), lv(st._act, self.ring_mesh)])
        self.off = np.array([lv(st._off, self.sun_mesh), lv(st._off, self.ring_mesh)])

    def advance(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """x and xdot in the package's channel order."""
        out_lanes, out_shaft = self.run(n_samples)
        x = np.empty((n_samples, 2, self.nc))
        x[:, :, self.sun_mesh] = out_lanes[:, 0:2, self.real_lane]
        x[:, :, self.ring_mesh] = out_lanes[:, 2:4, self.real_lane]
        x[:, :, self.num_meshes:] = out_shaft
        return x[:, 0], x[:, 1]

    def run(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The samples in lane order, as the kernel writes them (timed: the reordering above is numpy's
        work, about 100 ns per step, which the package's own output does not need)."""
        nst = self.c.shape[0]
        out_lanes = np.empty((n_samples, 4, self.nl))
        out_shaft = np.empty((n_samples, 2, max(nst - 1, 0)))
        kernel_fn = floor_advance_frozen if self.frozen else floor_advance_plain
        kernel_fn(n_samples, self.sub_steps, self.dtau_sample, self.u, self.v, self.c, self.s, self.om,
                  self.lane_stage, self.lane_first, self.lane_count, self.minv, self.acc0, self.coef, self.zeta,
                  self.act, self.off, self.shaft, self.b, out_lanes, out_shaft, self.work, self.lane_work)
        return out_lanes, out_shaft


# ---------------------------------------------------------------------------------------------------------------
# The specialised plain RK4: numba source generated for one structure (stages and planets), so that every index
# and trip count is a literal and LLVM unrolls the planet loops.

# rows of the specialised kernel's excitation table, per evaluation point: ebar, debar/dtau, kappa (the kernel's
# E, ED, KAP, so that a slice of its table is one of these)
SP_E, SP_ED, SP_KAP = range(3)
# the frozen-mode variant's rows: E and ED as above, then the frozen-mode force table's K = act kappa and
# C = K (ebar + off) + zeta debar (force = K (A u) + zeta (A v) - C, as kernel.rhs_frozen)
SP_KK, SP_CC = 2, 3
assert (SP_E, SP_ED, SP_KAP) == (kernel.E, kernel.ED, kernel.KAP)
#: the rotated stage phases are re-seeded from sin/cos of the integrated phases every this many steps
SP_RESEED_STEPS = 256


def specialised_source(body_offset: np.ndarray, planets: np.ndarray, mesh_offset: np.ndarray,
                       frozen: bool = False) -> str:
    """numba source of rhs and advance for this train's structure (the stepper's layout: bodies of stage n
    [sun, planets, carrier] from body_offset[n], meshes [sun-planet 1..N, ring-planet 1..N] from mesh_offset[n],
    shafts after the meshes).

    State y, shape (2 nb,): body displacements, then velocities. Excitation table ex, shape (3 * rows * nm,):
    at point p (0 start, 1 middle, 2 end of the step), row q, mesh l: ex[(rows p + q) nm + l], the rows SP_E,
    SP_ED, SP_KAP (3). frozen: RK4 in the frozen contact modes act, off (arguments of advance, the modes of the
    start, as the located scheme steps between contact changes), the rows SP_E, SP_ED, SP_KK, SP_CC (4).
    """
    nst = len(planets)
    nb_ = int(body_offset[-1] + planets[-1] + 2)
    nm = int(mesh_offset[-1] + 2 * planets[-1])
    rows = 4 if frozen else 3
    ny, npt = 2 * nb_, rows * nm
    stages = []
    for n in range(nst):
        sb, npl, m0 = int(body_offset[n]), int(planets[n]), int(mesh_offset[n])
        stages.append({"n": n, "sb": sb, "np": npl, "cb": sb + npl + 1, "m0": m0, "mr": m0 + npl, "m1": m0 + 2 * npl})
    src = [f"# generated for planets {tuple(int(p) for p in planets)}: {nb_} bodies, {nm} meshes, {nst - 1} shafts",
           "@_inline",
           "def rhs(y, ex, p, k, minv, acc0, zeta, shaft, b):",
           ("    '''k = dy/dtau at y, with the frozen-mode force table of point p.'''" if frozen else
            "    '''k = dy/dtau at y, with the excitation of point p; g(x) = x - clip(x, -b, b).'''"),
           f"    o = p * {npt}",
           f"    for j in range({nb_}):",
           f"        k[j] = y[{nb_} + j]"]
    for n in range(nst - 1):  # shaft n: carrier n to sun n + 1
        cb, sb = stages[n]["cb"], stages[n + 1]["sb"]
        src.append(f"    fsh{n} = shaft[{n}, 0] * (y[{cb}] - y[{sb}]) + shaft[{n}, 1] * (y[{nb_ + cb}] - y[{nb_ + sb}])")
    for g in stages:
        n, sb, cb, npl, m0, mr = g["n"], g["sb"], g["cb"], g["np"], g["m0"], g["mr"]
        src += [f"    # stage {n + 1}: sun {sb}, planets {sb + 1}-{sb + npl}, carrier {cb}",
                f"    us = y[{sb}]",
                f"    uc = y[{cb}]",
                f"    vs = y[{nb_ + sb}]",
                f"    vc = y[{nb_ + cb}]",
                "    fsum_s = 0.0",
                "    fsum_c = 0.0",
                f"    for i in range({npl}):",
                f"        up = y[{sb + 1} + i]",
                f"        vp = y[{nb_ + sb + 1} + i]",
                *([f"        fs = (ex[o + {SP_KK * nm + m0} + i] * (us - up - uc) + zeta[{m0} + i] * (vs - vp - vc)",
                   f"              - ex[o + {SP_CC * nm + m0} + i])",
                   f"        fr = (ex[o + {SP_KK * nm + mr} + i] * (up - uc) + zeta[{mr} + i] * (vp - vc)",
                   f"              - ex[o + {SP_CC * nm + mr} + i])"] if frozen else
                  [f"        xs = us - up - uc - ex[o + {SP_E * nm + m0} + i]",
                   f"        xr = up - uc - ex[o + {SP_E * nm + mr} + i]",
                   f"        fs = (ex[o + {SP_KAP * nm + m0} + i] * (xs - max(-b, min(b, xs)))",
                   f"              + zeta[{m0} + i] * (vs - vp - vc - ex[o + {SP_ED * nm + m0} + i]))",
                   f"        fr = (ex[o + {SP_KAP * nm + mr} + i] * (xr - max(-b, min(b, xr)))",
                   f"              + zeta[{mr} + i] * (vp - vc - ex[o + {SP_ED * nm + mr} + i]))"]),
                "        fsum_s += fs",
                "        fsum_c += fs + fr",
                f"        k[{nb_ + sb + 1} + i] = acc0[{sb + 1} + i] + minv[{sb + 1} + i] * (fs - fr)"]
        sun = f"acc0[{sb}] - minv[{sb}] * fsum_s"
        carrier = f"acc0[{cb}] + minv[{cb}] * fsum_c"
        if n > 0:
            sun = f"({sun}) + minv[{sb}] * fsh{n - 1}"
        if n < nst - 1:
            carrier = f"({carrier}) - minv[{cb}] * fsh{n}"
        src += [f"    k[{nb_ + sb}] = {sun}", f"    k[{nb_ + cb}] = {carrier}"]

    src += ["",
            "",
            "@_fast",
            ("def advance(n_samples, sub_steps, dtau_sample, y, cs, ph, step, om, coef, minv, acc0, zeta, shaft, b,"
             " out_x, out_xd, act, off):"),
            ("    '''RK4 in the frozen contact modes act, off" if frozen else "    '''Plain RK4 (act, off unused)")
            + ", sub_steps per sample; per sample out_x[k], out_xd[k] = all mesh and shaft",
            "    displacements and velocities in channel order. cs (cos, sin), ph (phases, rad) and step[0] (steps",
            "    taken) carry the stage phases between calls.'''",
            "    h = dtau_sample / sub_steps",
            "    hh = 0.5 * h",
            "    h6 = h / 6.0",
            f"    k1 = np.empty({ny})",
            f"    k2 = np.empty({ny})",
            f"    k3 = np.empty({ny})",
            f"    k4 = np.empty({ny})",
            f"    tmp = np.empty({ny})",
            f"    ex = np.empty({3 * npt})",
            "    count = step[0]"]
    for n in range(nst):
        src += [f"    w{n} = om[{n}]",
                f"    rc{n} = math.cos(0.5 * w{n} * h)",
                f"    rs{n} = math.sin(0.5 * w{n} * h)",
                f"    c{n} = cs[0, {n}]",
                f"    s{n} = cs[1, {n}]",
                f"    ph{n} = ph[{n}]"]
    src += ["    for kk in range(n_samples):",
            "        for _ in range(sub_steps):",
            f"            if count % {SP_RESEED_STEPS} == 0:"]
    for n in range(nst):
        src += [f"                ph{n} -= {kernel.TWO_PI!r} * math.floor(ph{n} / {kernel.TWO_PI!r})",
                f"                c{n} = math.cos(ph{n})",
                f"                s{n} = math.sin(ph{n})"]
    src.append("            count += 1")
    for n in range(nst):
        src += [f"            cm{n} = c{n} * rc{n} - s{n} * rs{n}",
                f"            sm{n} = s{n} * rc{n} + c{n} * rs{n}",
                f"            ce{n} = cm{n} * rc{n} - sm{n} * rs{n}",
                f"            se{n} = sm{n} * rc{n} + cm{n} * rs{n}"]
    for g in stages:  # the excitation at start, middle and end, one pass over the stage's meshes
        n = g["n"]
        src += [f"            for l in range({g['m0']}, {g['m1']}):",
                f"                pre = coef[{kernel.PRE}, l]",
                f"                pim = coef[{kernel.PIM}, l]",
                f"                km = coef[{kernel.KM}, l]",
                f"                kre = coef[{kernel.KRE}, l]",
                f"                kim = coef[{kernel.KIM}, l]"]
        for p, (cc, ss) in enumerate(((f"c{n}", f"s{n}"), (f"cm{n}", f"sm{n}"), (f"ce{n}", f"se{n}"))):
            if frozen:
                src += [f"                e = pre * {ss} + pim * {cc}",
                        f"                ed = w{n} * (pre * {cc} - pim * {ss})",
                        f"                kf = act[l] * (km + kre * {cc} - kim * {ss})",
                        f"                ex[{(rows * p + SP_E) * nm} + l] = e",
                        f"                ex[{(rows * p + SP_ED) * nm} + l] = ed",
                        f"                ex[{(rows * p + SP_KK) * nm} + l] = kf",
                        f"                ex[{(rows * p + SP_CC) * nm} + l] = kf * (e + off[l]) + zeta[l] * ed"]
            else:
                src += [f"                ex[{(rows * p + SP_E) * nm} + l] = pre * {ss} + pim * {cc}",
                        f"                ex[{(rows * p + SP_ED) * nm} + l] = w{n} * (pre * {cc} - pim * {ss})",
                        f"                ex[{(rows * p + SP_KAP) * nm} + l] = km + kre * {cc} - kim * {ss}"]
    args = "minv, acc0, zeta, shaft, b"
    src += [f"            rhs(y, ex, 0, k1, {args})",
            f"            for j in range({ny}):",
            "                tmp[j] = y[j] + hh * k1[j]",
            f"            rhs(tmp, ex, 1, k2, {args})",
            f"            for j in range({ny}):",
            "                tmp[j] = y[j] + hh * k2[j]",
            f"            rhs(tmp, ex, 1, k3, {args})",
            f"            for j in range({ny}):",
            "                tmp[j] = y[j] + h * k3[j]",
            f"            rhs(tmp, ex, 2, k4, {args})",
            f"            for j in range({ny}):",
            "                y[j] += h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])"]
    for n in range(nst):
        src += [f"            c{n} = ce{n}", f"            s{n} = se{n}", f"            ph{n} += w{n} * h"]
    src.append("        # the sample, with the excitation at the end of the last step")
    for g in stages:
        sb, cb, npl, m0, mr = g["sb"], g["cb"], g["np"], g["m0"], g["mr"]
        end_e, end_ed = (2 * rows + SP_E) * nm, (2 * rows + SP_ED) * nm
        src += [f"        us = y[{sb}]",
                f"        uc = y[{cb}]",
                f"        vs = y[{nb_ + sb}]",
                f"        vc = y[{nb_ + cb}]",
                f"        for i in range({npl}):",
                f"            up = y[{sb + 1} + i]",
                f"            vp = y[{nb_ + sb + 1} + i]",
                f"            out_x[kk, {m0} + i] = us - up - uc - ex[{end_e + m0} + i]",
                f"            out_xd[kk, {m0} + i] = vs - vp - vc - ex[{end_ed + m0} + i]",
                f"            out_x[kk, {mr} + i] = up - uc - ex[{end_e + mr} + i]",
                f"            out_xd[kk, {mr} + i] = vp - vc - ex[{end_ed + mr} + i]"]
    for n in range(nst - 1):
        cb, sb = stages[n]["cb"], stages[n + 1]["sb"]
        src += [f"        out_x[kk, {nm + n}] = y[{cb}] - y[{sb}]",
                f"        out_xd[kk, {nm + n}] = y[{nb_ + cb}] - y[{nb_ + sb}]"]
    for n in range(nst):
        src += [f"    cs[0, {n}] = c{n}", f"    cs[1, {n}] = s{n}", f"    ph[{n}] = ph{n}"]
    src.append("    step[0] = count")
    return "\n".join(src) + "\n"


def compile_specialised(st: MeshStepper, frozen: bool = False) -> tuple:
    """rhs and advance of specialised_source for the stepper's structure, as numba functions."""
    source = specialised_source(st._body_offset, st._planets, st._mesh_offset, frozen)
    namespace = {"math": math, "np": np, "_fast": _fast, "_inline": _inline}
    kind = "frozen-mode RK4" if frozen else "RK4"
    code = compile(source, f"<specialised {kind} for planets {tuple(st._planets)}>", "exec")
    exec(code, namespace)  # noqa: S102 - the source generated above
    return namespace["rhs"], namespace["advance"]


class SpecialisedRK4:
    """The stepper's train and initial state for the specialised plain RK4 (compiled for its structure); with
    frozen, RK4 in the contact modes of the stepper's initial state."""

    def __init__(self, st: MeshStepper, frozen: bool = False):
        self.rhs, self._advance = compile_specialised(st, frozen)
        self.nb = st.u.shape[0]
        self.nc = st.train.num_coordinates
        self.coef = np.ascontiguousarray(st._mesh.T)  # rows KM, KRE, KIM, PRE, PIM, ZETA; one column per mesh
        self.zeta = st._mesh[:, kernel.ZETA].copy()
        self.minv = st._minv.copy()
        self.acc0 = st._acc0.copy()
        self.shaft = st._shaft.copy()  # per shaft: stiffness, damping
        self.om = st._omega.copy()
        self.b = float(st.backlash)
        self.dtau_sample = st.dtau_sample
        self.sub_steps = st.sub_steps
        self.reset(st)

    def reset(self, st: MeshStepper) -> None:
        st.reset()
        self.y = np.concatenate([st.u, st.v])
        self.cs = np.array([st._c, st._s])
        self.ph = st.phase.copy()
        self.step = np.zeros(1, dtype=np.int64)
        self.act, self.off = st._act.copy(), st._off.copy()

    def run(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """x and xdot of the next n_samples in the package's channel order (as the kernel writes them)."""
        out_x = np.empty((n_samples, self.nc))
        out_xd = np.empty((n_samples, self.nc))
        self._advance(n_samples, self.sub_steps, self.dtau_sample, self.y, self.cs, self.ph, self.step, self.om,
                      self.coef, self.minv, self.acc0, self.zeta, self.shaft, self.b, out_x, out_xd, self.act,
                      self.off)
        return out_x, out_xd


def check_right_hand_sides(st: MeshStepper, specialised_rhs, specialised_frozen_rhs, seed: int = 1) -> float:
    """Largest difference between the floors' and the package kernel's accelerations (rhs_plain, with g(x),
    and fill_frozen + rhs_frozen; the specialised rhs against rhs_plain) at random states, stage phases and
    contact modes (-1, 0, +1 mixed), with shaft damping made nonzero so that every term counts. The
    specialised rhs (against rhs_plain) and the specialised frozen-mode rhs (against rhs_frozen) read their
    tables at a point taken in turn (start, middle, end), the others 1e3."""
    rng = np.random.default_rng(seed)
    shaft = st._shaft.copy()
    shaft[:, 1] = 0.3
    nm = st._num_meshes
    kern = st._kernel  # the kernel compiled for this structure
    worst = 0.0
    for trial in range(20):
        fl = FloorRK4(st)
        fl.shaft = np.ascontiguousarray(shaft.T)
        u, v = rng.normal(0.0, 2.0, st.u.shape), rng.normal(0.0, 2.0, st.v.shape)
        phase = rng.uniform(0.0, 2.0 * math.pi, st.phase.shape)
        c, s = np.cos(phase), np.sin(phase)
        mode = rng.integers(-1, 2, nm)
        act, off = (mode != 0).astype(float), mode * fl.b
        ex, pre = np.zeros((3, 5, nm)), np.zeros((3, 2, nm))  # kernel's work: excitation, frozen-mode table
        cs = np.zeros((8, c.shape[0]))
        cs[kern.C0], cs[kern.S0] = c, s
        kern.excitation(cs, kern.C0, kern.S0, st._omega, st._mesh, ex, kern.START, True)
        kern.fill_frozen(ex, kern.START, act, off, st._mesh, pre)
        model = st._model()
        model = (*model[:4], shaft, *model[5:])  # (mesh, omega, minv, acc0, shaft, ...): the damped shaft
        w = np.zeros((kern.W_ROWS, u.shape[0]))
        w[kern.W_U], w[kern.W_V] = u, v
        kern.rhs_plain(w, kern.W_U, kern.W_V, kern.W_K1, ex, kern.START, model, fl.b)
        kern.rhs_frozen(w, kern.W_U, kern.W_V, kern.W_K2, pre, kern.START, model)
        ref = w[[kern.W_K1, kern.W_K2]]

        real = fl.order >= 0
        lane_u = np.where(real, u[np.where(real, fl.order, 0)], 0.0)
        lane_v = np.where(real, v[np.where(real, fl.order, 0)], 0.0)
        fl.act = np.array([fl._lane_values(act, fl.sun_mesh), fl._lane_values(act, fl.ring_mesh)])
        fl.off = np.array([fl._lane_values(off, fl.sun_mesh), fl._lane_values(off, fl.ring_mesh)])
        for row, (excite, rhs) in enumerate(((_excite, _rhs), (_excite_frozen, _rhs_frozen))):
            kap, e, ed, f, kk, cc = (np.zeros((2, fl.nl)) for _ in range(6))
            acc = np.zeros(lane_u.shape[0])
            excite(c, s, fl.lane_stage, fl.om, fl.coef, fl.zeta, fl.act, fl.off, kap, e, ed, kk, cc)
            rhs(lane_u, lane_v, acc, fl.nl, c.shape[0], fl.lane_stage, fl.lane_first, fl.lane_count, fl.minv, fl.acc0,
                fl.zeta, fl.shaft, fl.b, kap, e, ed, kk, cc, f)
            worst = max(worst, float(np.max(np.abs(acc[real] - ref[row][fl.order[real]]))))

        point = trial % 3
        sp_ex = np.full((3, 3, nm), 1e3)  # the other points: far off (a NaN would slip through max())
        sp_ex[point] = ex[kernel.START, :3]  # rows E, ED, KAP
        dy = np.zeros(2 * u.shape[0])
        specialised_rhs(np.concatenate([u, v]), sp_ex.ravel(), point, dy, st._minv, st._acc0,
                        st._mesh[:, kernel.ZETA].copy(), shaft, fl.b)
        worst = max(worst, float(np.max(np.abs(dy - np.concatenate([v, ref[0]])))))
        sp_frozen = np.full((3, 4, nm), 1e3)
        sp_frozen[point, SP_E], sp_frozen[point, SP_ED] = ex[kernel.START, kernel.E], ex[kernel.START, kernel.ED]
        sp_frozen[point, SP_KK], sp_frozen[point, SP_CC] = pre[kernel.START, kernel.PK], pre[kernel.START, kernel.PC]
        specialised_frozen_rhs(np.concatenate([u, v]), sp_frozen.ravel(), point, dy, st._minv, st._acc0,
                               st._mesh[:, kernel.ZETA].copy(), shaft, fl.b)
        worst = max(worst, float(np.max(np.abs(dy - np.concatenate([v, ref[1]])))))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated span of each timed run, s")
    parser.add_argument("--repeats", type=int, default=9, help="rounds (best and median shown)")
    args = parser.parse_args()

    # plain RK4 at the located scheme's step: with the widest tolerance the stepper keeps its smallest number
    # of steps per sample (at the preset's 1e-4 it takes 37, plain RK4 being second order at the kinks)
    plain = MeshStepper(load_parameters([PAPER], ["contact_method=plain", f"tolerance={PLAIN_TOLERANCE}"]),
                        SAMPLE_RATE)
    located = MeshStepper(load_parameters([PAPER]), SAMPLE_RATE)
    if plain.sub_steps != located.sub_steps:
        raise SystemExit(f"plain RK4 takes {plain.sub_steps} steps per sample at tolerance {PLAIN_TOLERANCE}, the"
                         f" located scheme {located.sub_steps}: the floors are timed at the located scheme's step")
    floor = FloorRK4(plain)
    frozen = FloorRK4(plain, frozen=True)
    specialised = SpecialisedRK4(plain)
    specialised_frozen = SpecialisedRK4(plain, frozen=True)

    # Each floor must be the package's computation. First their right-hand sides against the kernel's own, at
    # random states and mixed contact modes:
    d_rhs = check_right_hand_sides(plain, specialised.rhs, specialised_frozen.rhs)
    print(f"floor right-hand sides (lanes and specialised: g(x), frozen modes) against kernel.rhs_plain and"
          f" kernel.rhs_frozen at 20 random states with mixed contact modes and shaft damping:"
          f" max difference {d_rhs:.2e}")
    if not d_rhs <= 1e-12:
        raise SystemExit("the floors' right-hand sides differ from the kernel's: not timing them")
    # Then whole runs. The plain ones: the package's plain RK4, to round-off, up
    # to the first Poincare event (the package cuts a step there; the floors do not look for events). The
    # frozen one: the same at backlash 0, where every mesh is in contact for good and g(x) = x, so frozen
    # modes are exact. The specialised one to 1e-12 of the largest |x| or |xdot| (at least 1).
    plain0 = MeshStepper(load_parameters([PAPER], ["contact_method=plain", "backlash=0",
                                                   f"tolerance={PLAIN_TOLERANCE}"]), SAMPLE_RATE)
    frozen0 = FloorRK4(plain0, frozen=True)
    specialised_frozen0 = SpecialisedRK4(plain0, frozen=True)
    checks = (("plain, lanes", floor.advance, floor.reset, plain, 1e-9),
              ("frozen modes, lanes, backlash 0", frozen0.advance, frozen0.reset, plain0, 1e-9),
              ("plain, specialised", specialised.run, specialised.reset, plain, 1e-12),
              ("frozen modes, specialised, backlash 0", specialised_frozen0.run, specialised_frozen0.reset, plain0,
               1e-9))
    for name, go, reset, st, tol in checks:
        n_check = int(2.0 * math.pi / st._omega[0] / st.dtau_sample)
        st.reset()
        ref = st.advance(n_check)
        reset(st)
        x, xd = go(n_check)
        dx = max(float(np.max(np.abs(x - ref.x))), float(np.max(np.abs(xd - ref.xdot))))
        scale = max(1.0, float(np.max(np.abs(ref.x))), float(np.max(np.abs(ref.xdot))))
        print(f"floor RK4 ({name}) against the package's plain RK4 over the {n_check} samples"
              f" ({n_check * st.sub_steps} steps) before the first Poincare event: max difference {dx:.2e}"
              f" (max |x| {float(np.max(np.abs(ref.x))):.2f}, max |xdot| {float(np.max(np.abs(ref.xdot))):.2f})")
        if not dx <= tol * scale:
            raise SystemExit(f"the floor kernel ({name}) does not reproduce the package's plain RK4: not timing it")

    n = round(args.seconds * SAMPLE_RATE)
    located.advance(2)
    specialised_frozen.run(2)  # compiled here, not in its first timed round (the checks ran another instance)
    runs = {
        "package, located (default)": (lambda: located.reset(), lambda: located.advance(n), located.sub_steps),
        "package, plain RK4": (lambda: plain.reset(), lambda: plain.advance(n), plain.sub_steps),
        "floor: plain RK4, lanes": (lambda: floor.reset(plain), lambda: floor.run(n), floor.sub_steps),
        "floor: RK4 in frozen contact modes, lanes": (lambda: frozen.reset(plain), lambda: frozen.run(n),
                                                      frozen.sub_steps),
        "floor: plain RK4, specialised": (lambda: specialised.reset(plain), lambda: specialised.run(n),
                                          specialised.sub_steps),
        "floor: RK4 in frozen contact modes, specialised": (lambda: specialised_frozen.reset(plain),
                                                            lambda: specialised_frozen.run(n),
                                                            specialised_frozen.sub_steps),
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
