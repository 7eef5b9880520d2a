"""Compiled kernel for many gear trains of one structure at once, the trains as vector lanes (numba).

Each lane is one gearbox with its own parameters, faults, speed and state, integrated by the algorithm of
:mod:`.kernel` (RK4 at sub_steps steps per sample, the located contact scheme, Poincare events stepped to
exactly, the excitation by rotation with resynchronisation every RESYNC_SAMPLES samples); every lane gives
what the gearbox gives run alone in :class:`.stepper.MeshStepper` at the same steps per sample. The
control logic is the kernel's, per lane and scalar, and calls the kernel's scalar helpers (_gap, _exit,
_crossing, _predicted_exit, _refine_sigma, _region); the expensive part, the RK4 trial step (excitation at
its middle and end, frozen-mode force tables, the three right-hand sides, the mesh state at its end), and
the start's right-hand side, run for LANES lanes in one pass whose loop over lanes is vectorised (AVX2:
four doubles). Like kernel.py, this module is compiled for one structure, ``PLANETS``; :mod:`.structures`
writes a copy with another ``PLANETS`` line for any other train.

Layout. A batch is groups of LANES lanes. Group g holds every per-lane quantity of its lanes in one flat
row ``lanes[g]``: row r (a number below) of lane i at ``lanes[g][r * LANES + i]`` (floats; integers alike
in ``ilanes[g]``): lanes innermost. All rows of a group lie at constant distances from one base, so the
compiler proves the lane loops free of aliasing; with each quantity an array of its own, [NBOD, M] and so
on, it needs a run-time overlap check per pair of arrays in a loop and gives up ("too many memory
checks"), and the loops stay scalar. The loops over the four lanes are unrolled whole, so only numba's
superword-level vectoriser packs them into vectors: :func:`.structures.lanes_vectorised` turns it on for
this module's compile (numba leaves it off; without it the passes ran 3.1x slower). One lane's control
reads its rows the same way, ``F[row * LANES + m]``, not through a strided view ``F[m::LANES]``: at
constant distances from one base the compiler keeps values in registers across stores; through a view of
run-time stride it reloads them (the whole batch ran 1.25x slower). Rows: see the R_ (float) and I_
(integer) constants; a lane's excitation row holds the kernel's quantities E..KD in the kernel's order,
and the model tables are the stepper's (mesh, omega, minv, acc0, shaft, fault, kick_dir, kick_damp;
mesh and fault column by column, kick_dir and kick_damp mesh by mesh).

How the batch handles steps cut at different times. Every lane runs its own state machine; the lanes
of a group advance together in rounds. In a round, every lane that needs a trial step (state S_START: a
step from a new start, its size from its own prediction; S_REDO: the same start again, shorter, up to a
located contact change) has its trial set up: its own target (its next nominal step boundary or its own
Poincare event, at its own speed), its own step h (cut by its prediction), the rotation of its phases
over h. One vectorised pass computes the start's accelerations and mesh state for all lanes, one the
trial steps of all lanes, each with its own h. Then each lane takes its result as the kernel would:
accept (the step's end becomes its state, in one masked pass over the lanes), switch with a correcting
kick, redo shorter, switch a graze in place, reach its target, record its Poincare event, end a sample,
resynchronise, write the sample. A lane whose samples of this call are done, or that diverged, sits out
the remaining rounds (its slot is computed and ignored). Lanes are not held at sample boundaries: a lane
that needs fewer steps for a sample goes on with its next one, so lanes idle only at the call's end.
The counter I_COUNT + C_ROUNDS counts the rounds a lane's group ran, C_TRIALS the trials the lane took;
1 - trials / rounds is its idle fraction.

Contract with the stepper (batch.BatchStepper)
----------------------------------------------
``advance(n_samples, lanes, ilanes, config, out)`` integrates n_samples samples of every lane in state
S_READY. ``config`` = (sub_steps, max_splits, divergence_limit); sub_steps is common to all lanes. Each
lane's I_DONE (samples written), I_NEV (events written) and I_STATUS (the kernel's STATUS_ codes) say
what came out; a lane that diverged ends in S_DIVERGED and is not advanced again. ``out`` = (tau[M, n],
x[M, n, NC], xd[M, n, NC], phase[M, n, NST], cs[2, M, n, NST], turns[M, n, NST], ev_tau[M, E],
ev_x[M, E, NC], ev_xd[M, E, NC]), M the number of real lanes (lanes beyond M are padding, in S_PAD).
Between calls, the stepper may change a lane's model rows and state; it sets I_EX_VALID to 0 when the
start's excitation row no longer holds (a change of phase, state or excitation). Pending switches (a
switch made ahead of its crossing in the call's last step): I_PENDING counts them, then their meshes
and modes before; the rows W_EARLY_U and W_EARLY_V hold the state before those kicks, as in kernel.py.
Splitting a run into calls of any size gives bit-identical results.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from gear_dynamics_ros.solver.kernel import (
    C_CROSSINGS,
    C_GRAZES,
    C_KICKS,
    C_STEPS,
    C_TRIALS,
    ED,
    EDD,
    F_ERROR,
    F_PERIOD,
    F_PHASE,
    F_RESIDUE,
    F_STIFFNESS,
    KAP,
    KD,
    KIM,
    KM,
    KRE,
    PIM,
    PRE,
    RESYNC_SAMPLES,
    STATUS_DIVERGED,
    STATUS_EVENT_OVERFLOW,
    STATUS_OK,
    TWO_PI,
    ZETA,
    E,
    _crossing,
    _exit,
    _gap,
    _predicted_exit,
    _refine_sigma,
    _region,
    mul_add,
)

#: planets per stage of the train this module is compiled for (structures.py rewrites this line)
PLANETS = (3, 4)

NST = len(PLANETS)
BODY_OFFSET = tuple(sum(p + 2 for p in PLANETS[:n]) for n in range(NST))
MESH_OFFSET = tuple(sum(2 * p for p in PLANETS[:n]) for n in range(NST))
NBOD = sum(p + 2 for p in PLANETS)
NM = 2 * sum(PLANETS)
NC = NM + NST - 1
MESH_STAGE = tuple(n for n in range(NST) for _ in range(2 * PLANETS[n]))

#: lanes per group: one AVX2 vector of doubles
LANES = 4
START, MID, END = 0, 1, 2
NEX = 5  # excitation quantities per mesh (kernel's E..KD)
PK, PC = 0, 1  # frozen-mode force table: force = K (A u) + zeta (A v) - C
# body rows (x NBOD): as kernel.py's w, the state before early kicks last
W_U, W_V, W_K1, W_K2, W_K3, W_K4, W_TU, W_TV2, W_TV3, W_TV4, W_NEW_U, W_NEW_V, W_EARLY_U, W_EARLY_V = range(14)
W_ROWS = 14
# mesh-state rows (x NC): start, end, their accelerations, a report's
X0, XD0, X1, XD1, XDD0, XDD1, XR, XDR = range(8)
MX_ROWS = 8
# phase cos/sin rows (x NST): now, middle and end of the trial, the nominal step's and the trial's half rotation
C0, S0, CM, SM, CE, SE, ROT_C, ROT_S, TR_C, TR_S = range(10)
CS_ROWS = 10

# float rows of a lane
R_W = 0
R_EX = R_W + W_ROWS * NBOD  # [point, quantity, mesh]
R_FROZEN = R_EX + 3 * NEX * NM  # [point, PK/PC, mesh]
R_MX = R_FROZEN + 3 * 2 * NM  # [row, coordinate]
R_CS = R_MX + MX_ROWS * NC  # [row, stage]
R_PHASE = R_CS + CS_ROWS * NST
R_ACT = R_PHASE + NST
R_OFF = R_ACT + NM
R_SIG = R_OFF + NM  # time since the crossing of each contact change at a step's end (kernel's cand_sig)
# time, the target, the step to it, the trial step, 1.0 where the trial is accepted, sample interval, nominal
# step, half clearance, switch window (all tau but the clearance)
R_TAU, R_TARGET, R_H, R_HS, R_ACCEPT, R_DTAU, R_HNOM, R_B, R_WINDOW = range(R_SIG + NM, R_SIG + NM + 9)
R_MESH = R_WINDOW + 1  # [column KM..ZETA, mesh]
R_OMEGA = R_MESH + 6 * NM
R_MINV = R_OMEGA + NST
R_ACC0 = R_MINV + NBOD
R_SHAFT = R_ACC0 + NBOD  # [stiffness/damping, shaft]
R_FAULT = R_SHAFT + 2 * (NST - 1)  # [column F_PERIOD..F_PHASE, mesh]
R_KDIR = R_FAULT + 5 * NM  # [mesh, body]
R_KDAMP = R_KDIR + NM * NBOD
F_ROWS = R_KDAMP + NM * NBOD

# integer rows of a lane
I_TURNS = 0
I_MODE = I_TURNS + NST
I_CAND = I_MODE + NM  # [mesh / new mode, change]
I_PENDING = I_CAND + 2 * NM  # count, meshes, modes before
I_COUNT = I_PENDING + 1 + 2 * NM  # kernel's counters C_STEPS..C_KICKS, then C_ROUNDS
C_ROUNDS = 5
(I_STATE, I_J, I_SPLITS, I_EVENT, I_SAMPLE, I_K, I_DONE, I_NEV, I_STATUS, I_GRAZE, I_EX_VALID, I_PRE_OK, I_EARLY,
 I_NCAND, I_FAULTY, I_OUTCOME, I_LANE) = range(I_COUNT + 6, I_COUNT + 23)
I_ROWS = I_COUNT + 23

# lane states: needs a trial from a new start; needs a shorter trial from the same start; its samples of the
# call are done (or it waits for the call); diverged; padding
S_START, S_REDO, S_READY, S_DIVERGED, S_PAD = range(5)
# where the lane's control resumes: choose the next target; step towards the present one
AT_TARGET, AT_ITER = 0, 1
# a trial's outcome
O_NONE, O_ACCEPT, O_GRAZE = 0, 1, 2

_FLAGS = {"cache": True, "nogil": True, "fastmath": {"arcp"}}
_jit = nb.njit(_nrt=False, **_FLAGS)
_inline = nb.njit(_nrt=False, inline="always", **_FLAGS)
# kernel._crossing, compiled once rather than inlined at its two sites
_crossing_outlined = _jit(getattr(_crossing, "py_func", _crossing))


# ---------------------------------------------------------------- per-lane arithmetic (lanes lo..hi-1)


@_inline
def _excitation(F, lo, hi, rc, rs, point, derivs):
    """The excitation of point from the phase cosines in cs row rc and sines in row rs (kernel.excitation)."""
    for n in range(NST):
        for l in range(MESH_OFFSET[n], MESH_OFFSET[n] + 2 * PLANETS[n]):
            for m in range(lo, hi):
                cn, sn = F[(R_CS + rc * NST + n) * LANES + m], F[(R_CS + rs * NST + n) * LANES + m]
                wn = F[(R_OMEGA + n) * LANES + m]
                pre_, pim = F[(R_MESH + PRE * NM + l) * LANES + m], F[(R_MESH + PIM * NM + l) * LANES + m]
                kre, kim = F[(R_MESH + KRE * NM + l) * LANES + m], F[(R_MESH + KIM * NM + l) * LANES + m]
                row = R_EX + point * NEX * NM + l
                e = mul_add(pre_, sn, pim * cn)
                F[(row + E * NM) * LANES + m] = e
                F[(row + ED * NM) * LANES + m] = wn * mul_add(pre_, cn, -(pim * sn))
                F[(row + KAP * NM) * LANES + m] = mul_add(-kim, sn, mul_add(kre, cn, F[(R_MESH + KM * NM + l) * LANES + m]))
                if derivs:
                    F[(row + EDD * NM) * LANES + m] = -wn * wn * e
                    F[(row + KD * NM) * LANES + m] = -wn * mul_add(kre, sn, kim * cn)


@_inline
def _faults(F, I, m, point, dt):
    """Lane m's tooth faults on top of the excitation of point, dt after its phases (kernel.apply_faults)."""
    for l in range(NM):
        period = F[(R_FAULT + F_PERIOD * NM + l) * LANES + m]
        if period == 0.0:
            continue
        n = MESH_STAGE[l]
        omega = F[(R_OMEGA + n) * LANES + m]
        total = I[(I_TURNS + n) * LANES + m] + (F[(R_PHASE + n) * LANES + m] + omega * dt
                                                + F[(R_FAULT + F_PHASE * NM + l) * LANES + m]) / TWO_PI
        k = math.floor(total)
        if (k - F[(R_FAULT + F_RESIDUE * NM + l) * LANES + m]) % period != 0.0:
            continue
        frac = total - k
        sn = math.sin(math.pi * frac)
        pulse = sn * sn
        depth, rise = F[(R_FAULT + F_STIFFNESS * NM + l) * LANES + m], 0.5 * omega * math.sin(TWO_PI * frac)
        error = F[(R_FAULT + F_ERROR * NM + l) * LANES + m]
        row = R_EX + point * NEX * NM + l
        kap, kd = (row + KAP * NM) * LANES + m, (row + KD * NM) * LANES + m
        F[kd] = F[kd] * (1.0 - depth * pulse) - F[kap] * depth * rise
        F[kap] *= 1.0 - depth * pulse
        F[(row + E * NM) * LANES + m] += error * pulse
        F[(row + ED * NM) * LANES + m] += error * rise
        F[(row + EDD * NM) * LANES + m] += error * 0.5 * omega * omega * math.cos(TWO_PI * frac)


@_inline
def _fill_frozen_mesh(F, m, point, l):
    """The frozen-mode force table of mesh l at point: K = act kappa, C = K (ebar + off) + zeta debar."""
    row = R_EX + point * NEX * NM + l
    k = F[(R_ACT + l) * LANES + m] * F[(row + KAP * NM) * LANES + m]
    F[(R_FROZEN + (2 * point + PK) * NM + l) * LANES + m] = k
    F[(R_FROZEN + (2 * point + PC) * NM + l) * LANES + m] = mul_add(
        k, F[(row + E * NM) * LANES + m] + F[(R_OFF + l) * LANES + m],
        F[(R_MESH + ZETA * NM + l) * LANES + m] * F[(row + ED * NM) * LANES + m])


@_inline
def _fill_frozen(F, lo, hi, point):
    for l in range(NM):
        for m in range(lo, hi):
            _fill_frozen_mesh(F, m, point, l)


@_inline
def _rhs(F, ru, rv, ra, point):
    """Accelerations into body row ra at displacements ru, velocities rv, from the frozen-mode table of point
    (kernel.rhs_frozen), all lanes."""
    pk, pc = R_FROZEN + (2 * point + PK) * NM, R_FROZEN + (2 * point + PC) * NM
    u, v, a = R_W + ru * NBOD, R_W + rv * NBOD, R_W + ra * NBOD
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        for m in range(LANES):
            us, uc = F[(u + sb) * LANES + m], F[(u + cb) * LANES + m]
            vs, vc = F[(v + sb) * LANES + m], F[(v + cb) * LANES + m]
            fsum_s = 0.0
            fsum_c = 0.0
            for i in range(npl):
                p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
                up, vp = F[(u + p) * LANES + m], F[(v + p) * LANES + m]
                fs = mul_add(F[(pk + ls) * LANES + m], us - up - uc,
                          F[(R_MESH + ZETA * NM + ls) * LANES + m] * (vs - vp - vc)) - F[(pc + ls) * LANES + m]
                fr = mul_add(F[(pk + lr) * LANES + m], up - uc,
                          F[(R_MESH + ZETA * NM + lr) * LANES + m] * (vp - vc)) - F[(pc + lr) * LANES + m]
                fsum_s += fs
                fsum_c += fs + fr
                F[(a + p) * LANES + m] = mul_add(F[(R_MINV + p) * LANES + m], fs - fr, F[(R_ACC0 + p) * LANES + m])
            F[(a + sb) * LANES + m] = mul_add(-F[(R_MINV + sb) * LANES + m], fsum_s, F[(R_ACC0 + sb) * LANES + m])
            F[(a + cb) * LANES + m] = mul_add(F[(R_MINV + cb) * LANES + m], fsum_c, F[(R_ACC0 + cb) * LANES + m])
    for j in range(NST - 1):
        cb = BODY_OFFSET[j] + PLANETS[j] + 1
        sb = BODY_OFFSET[j + 1]
        for m in range(LANES):
            f = mul_add(F[(R_SHAFT + j) * LANES + m], F[(u + cb) * LANES + m] - F[(u + sb) * LANES + m],
                     F[(R_SHAFT + NST - 1 + j) * LANES + m] * (F[(v + cb) * LANES + m] - F[(v + sb) * LANES + m]))
            F[(a + cb) * LANES + m] = mul_add(-F[(R_MINV + cb) * LANES + m], f, F[(a + cb) * LANES + m])
            F[(a + sb) * LANES + m] = mul_add(F[(R_MINV + sb) * LANES + m], f, F[(a + sb) * LANES + m])


@_inline
def _mesh_state(F, lo, hi, ru, rv, point, rx, rxd):
    """xbar = A ubar - ebar and its rate at body rows ru, rv into mesh-state rows rx, rxd (kernel.mesh_state)."""
    u, v, ex = R_W + ru * NBOD, R_W + rv * NBOD, R_EX + point * NEX * NM
    x, xd = R_MX + rx * NC, R_MX + rxd * NC
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        for m in range(lo, hi):
            us, uc, vs, vc = F[(u + sb) * LANES + m], F[(u + cb) * LANES + m], F[(v + sb) * LANES + m], F[(v + cb) * LANES + m]
            for i in range(npl):
                p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
                up, vp = F[(u + p) * LANES + m], F[(v + p) * LANES + m]
                F[(x + ls) * LANES + m] = us - up - uc - F[(ex + E * NM + ls) * LANES + m]
                F[(xd + ls) * LANES + m] = vs - vp - vc - F[(ex + ED * NM + ls) * LANES + m]
                F[(x + lr) * LANES + m] = up - uc - F[(ex + E * NM + lr) * LANES + m]
                F[(xd + lr) * LANES + m] = vp - vc - F[(ex + ED * NM + lr) * LANES + m]
    for j in range(NST - 1):
        cb = BODY_OFFSET[j] + PLANETS[j] + 1
        sb = BODY_OFFSET[j + 1]
        for m in range(lo, hi):
            F[(x + NM + j) * LANES + m] = F[(u + cb) * LANES + m] - F[(u + sb) * LANES + m]
            F[(xd + NM + j) * LANES + m] = F[(v + cb) * LANES + m] - F[(v + sb) * LANES + m]


@_inline
def _mesh_accel(F, lo, hi, ra, point, rxdd):
    """d2xbar/dtau2 of the meshes from body row ra into mesh-state row rxdd (kernel.mesh_accel)."""
    a, edd, xdd = R_W + ra * NBOD, R_EX + (point * NEX + EDD) * NM, R_MX + rxdd * NC
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        for m in range(lo, hi):
            for i in range(npl):
                p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
                F[(xdd + ls) * LANES + m] = (F[(a + sb) * LANES + m] - F[(a + p) * LANES + m] - F[(a + cb) * LANES + m]
                                             - F[(edd + ls) * LANES + m])
                F[(xdd + lr) * LANES + m] = F[(a + p) * LANES + m] - F[(a + cb) * LANES + m] - F[(edd + lr) * LANES + m]


# ---------------------------------------------------------------- the vectorised passes


@_jit
def _start_pass(F):
    """All lanes: the start's accelerations (W_K1), mesh state (X0, XD0) and mesh accelerations (XDD0)."""
    _rhs(F, W_U, W_V, W_K1, START)
    _mesh_state(F, 0, LANES, W_U, W_V, START, X0, XD0)
    _mesh_accel(F, 0, LANES, W_K1, START, XDD0)


@_inline
def _stage_rows(F, scale, rv, rk, rt_u, rt_v):
    """Trial rows for an RK4 stage: rt_u = u + scale hs v, rt_v = v + scale hs k (rv, rk: body rows)."""
    for q in range(NBOD):
        for m in range(LANES):
            hh = scale * F[R_HS * LANES + m]
            F[(R_W + rt_u * NBOD + q) * LANES + m] = mul_add(hh, F[(R_W + rv * NBOD + q) * LANES + m],
                                                          F[(R_W + W_U * NBOD + q) * LANES + m])
            F[(R_W + rt_v * NBOD + q) * LANES + m] = mul_add(hh, F[(R_W + rk * NBOD + q) * LANES + m],
                                                          F[(R_W + W_V * NBOD + q) * LANES + m])


@_jit
def _trial_pass(F, I):
    """All lanes: the RK4 trial step of R_HS from the start (kernel._prepare, fill_frozen, rk4, mesh_state),
    its result in W_NEW_U, W_NEW_V, the end's mesh state in X1, XD1."""
    for n in range(NST):
        for m in range(LANES):
            rc, rs = F[(R_CS + TR_C * NST + n) * LANES + m], F[(R_CS + TR_S * NST + n) * LANES + m]
            c0, s0 = F[(R_CS + C0 * NST + n) * LANES + m], F[(R_CS + S0 * NST + n) * LANES + m]
            cm = mul_add(c0, rc, -(s0 * rs))
            sm = mul_add(s0, rc, c0 * rs)
            F[(R_CS + CM * NST + n) * LANES + m] = cm
            F[(R_CS + SM * NST + n) * LANES + m] = sm
            F[(R_CS + CE * NST + n) * LANES + m] = mul_add(cm, rc, -(sm * rs))
            F[(R_CS + SE * NST + n) * LANES + m] = mul_add(sm, rc, cm * rs)
    _excitation(F, 0, LANES, CM, SM, MID, False)
    _excitation(F, 0, LANES, CE, SE, END, True)
    for m in range(LANES):
        if I[I_FAULTY * LANES + m] and I[I_STATE * LANES + m] <= S_REDO:
            hs = F[R_HS * LANES + m]
            _faults(F, I, m, MID, 0.5 * hs)
            _faults(F, I, m, END, hs)
    _fill_frozen(F, 0, LANES, MID)
    _fill_frozen(F, 0, LANES, END)
    _stage_rows(F, 0.5, W_V, W_K1, W_TU, W_TV2)
    _rhs(F, W_TU, W_TV2, W_K2, MID)
    _stage_rows(F, 0.5, W_TV2, W_K2, W_TU, W_TV3)
    _rhs(F, W_TU, W_TV3, W_K3, MID)
    _stage_rows(F, 1.0, W_TV3, W_K3, W_TU, W_TV4)
    _rhs(F, W_TU, W_TV4, W_K4, END)
    for q in range(NBOD):
        for m in range(LANES):
            h6 = F[R_HS * LANES + m] / 6.0  # the sums below: 2 x is exact, so fused or not they round alike
            F[(R_W + W_NEW_U * NBOD + q) * LANES + m] = mul_add(h6, (
                F[(R_W + W_V * NBOD + q) * LANES + m] + 2.0 * F[(R_W + W_TV2 * NBOD + q) * LANES + m]
                + 2.0 * F[(R_W + W_TV3 * NBOD + q) * LANES + m] + F[(R_W + W_TV4 * NBOD + q) * LANES + m]),
                F[(R_W + W_U * NBOD + q) * LANES + m])
            F[(R_W + W_NEW_V * NBOD + q) * LANES + m] = mul_add(h6, (
                F[(R_W + W_K1 * NBOD + q) * LANES + m] + 2.0 * F[(R_W + W_K2 * NBOD + q) * LANES + m]
                + 2.0 * F[(R_W + W_K3 * NBOD + q) * LANES + m] + F[(R_W + W_K4 * NBOD + q) * LANES + m]),
                F[(R_W + W_V * NBOD + q) * LANES + m])
    _mesh_state(F, 0, LANES, W_NEW_U, W_NEW_V, END, X1, XD1)


@_inline
def _take_rows(F, dst, src, count):
    """Rows src.. into rows dst.. in the lanes whose R_ACCEPT is set."""
    for r in range(count):
        for m in range(LANES):
            keep = F[R_ACCEPT * LANES + m] == 0.0
            F[(dst + r) * LANES + m] = F[(dst + r) * LANES + m] if keep else F[(src + r) * LANES + m]


@_inline
def _copy_rows(F, dst, src, count):
    """Rows src.. into rows dst.. in every lane (one contiguous stretch: the lanes are innermost)."""
    for r in range(count * LANES):
        F[dst * LANES + r] = F[src * LANES + r]


@_jit
def _accept_pass(F):
    """Lanes whose trial is accepted: its end (state, phase cos/sin, excitation, force table) is the start."""
    every = True
    for m in range(LANES):
        every = every and F[R_ACCEPT * LANES + m] != 0.0
    if every:  # the common case: plain copies, which vectorise (the masked select compiles to scalar loads)
        _copy_rows(F, R_W + W_U * NBOD, R_W + W_NEW_U * NBOD, 2 * NBOD)
        _copy_rows(F, R_CS + C0 * NST, R_CS + CE * NST, 2 * NST)
        _copy_rows(F, R_EX + START * NEX * NM, R_EX + END * NEX * NM, NEX * NM)
        _copy_rows(F, R_FROZEN + 2 * START * NM, R_FROZEN + 2 * END * NM, 2 * NM)
        return
    _take_rows(F, R_W + W_U * NBOD, R_W + W_NEW_U * NBOD, 2 * NBOD)
    _take_rows(F, R_CS + C0 * NST, R_CS + CE * NST, 2 * NST)
    _take_rows(F, R_EX + START * NEX * NM, R_EX + END * NEX * NM, NEX * NM)
    _take_rows(F, R_FROZEN + 2 * START * NM, R_FROZEN + 2 * END * NM, 2 * NM)


# ---------------------------------------------------------------- one lane's control (lane m of F, I)


@_inline
def _set_mode(F, I, m, l, mode):
    I[(I_MODE + l) * LANES + m] = mode
    F[(R_ACT + l) * LANES + m] = 1.0 if mode != 0 else 0.0
    F[(R_OFF + l) * LANES + m] = mode * F[R_B * LANES + m]


@_jit
def _start_excitation(F, I, m):
    """The start's excitation of lane m at its present phases, tooth faults included (kernel.excitation_at_phase)."""
    _excitation(F, m, m + 1, C0, S0, START, True)
    if I[I_FAULTY * LANES + m]:
        _faults(F, I, m, START, 0.0)


@_inline
def _predict(F, I, m):
    """Lane m's trial step from a new start (kernel._predicted_step), and its half rotation."""
    h, h_nom, b, window = F[R_H * LANES + m], F[R_HNOM * LANES + m], F[R_B * LANES + m], F[R_WINDOW * LANES + m]
    if I[I_STATE * LANES + m] == S_START:
        hs = h
        for l in range(NM):
            x0 = F[(R_MX + X0 * NC + l) * LANES + m]
            xd0, xdd0 = F[(R_MX + XD0 * NC + l) * LANES + m], F[(R_MX + XDD0 * NC + l) * LANES + m]
            mode = I[(I_MODE + l) * LANES + m]
            if _gap(x0, mode, b) <= (abs(xd0) + 0.5 * abs(xdd0) * hs) * hs:
                hs = _predicted_exit(x0, xd0, xdd0, mode, b, hs)
        if h - hs <= window:
            hs = h
        F[R_HS * LANES + m] = max(hs, 1e-9 * h_nom)
    hs = F[R_HS * LANES + m]
    for n in range(NST):
        if hs == h_nom:
            rc, rs = F[(R_CS + ROT_C * NST + n) * LANES + m], F[(R_CS + ROT_S * NST + n) * LANES + m]
        else:
            half = 0.5 * F[(R_OMEGA + n) * LANES + m] * hs
            rc, rs = math.cos(half), math.sin(half)
        F[(R_CS + TR_C * NST + n) * LANES + m] = rc
        F[(R_CS + TR_S * NST + n) * LANES + m] = rs



# inlined, as _switch_at_end: called per lane per round, as calls of their own the batch ran 1.15x slower
@_inline
def _changes_at_end(F, I, m, hs):
    """kernel._changes_at_end for lane m: the changes to switch at the trial's end (I_CAND, R_SIG, I_NCAND)
    and the earliest one to locate instead, as (fraction of the step, mesh), mesh -1 if none."""
    b, window = F[R_B * LANES + m], F[R_WINDOW * LANES + m]
    frac, which, n_cand = 1.0, -1, 0
    for l in range(NM):
        x1, xd1 = F[(R_MX + X1 * NC + l) * LANES + m], F[(R_MX + XD1 * NC + l) * LANES + m]
        mode = I[(I_MODE + l) * LANES + m]
        if _gap(x1, mode, b) <= abs(xd1) * window:
            nmode, sig = _exit(x1, xd1, mode, b, window)
            if nmode == 2:
                x0, xd0 = F[(R_MX + X0 * NC + l) * LANES + m], F[(R_MX + XD0 * NC + l) * LANES + m]
                fl, _ = _crossing_outlined(x0, xd0, x1, xd1, hs, mode, _region(x1, b), b, 0.0)
                if fl < frac:
                    frac, which = fl, l
            elif nmode != mode:
                I[(I_CAND + n_cand) * LANES + m], I[(I_CAND + NM + n_cand) * LANES + m] = l, nmode
                F[(R_SIG + n_cand) * LANES + m] = sig
                n_cand += 1
    if n_cand > 0:
        # as the kernel: the end's mesh accelerations from RK4's last stage (old modes)
        _mesh_accel(F, m, m + 1, W_K4, END, XDD1)
        kept = 0
        for c in range(n_cand):
            l, nmode, guess = I[(I_CAND + c) * LANES + m], I[(I_CAND + NM + c) * LANES + m], F[(R_SIG + c) * LANES + m]
            x1, xd1 = F[(R_MX + X1 * NC + l) * LANES + m], F[(R_MX + XD1 * NC + l) * LANES + m]
            mode = I[(I_MODE + l) * LANES + m]
            sig = _refine_sigma(x1, xd1, F[(R_MX + XDD1 * NC + l) * LANES + m], mode, nmode, b, guess, window)
            if sig == sig:  # noqa: PLR0124 - nan: not a clean crossing
                I[(I_CAND + kept) * LANES + m], I[(I_CAND + NM + kept) * LANES + m] = l, nmode
                F[(R_SIG + kept) * LANES + m] = sig
                kept += 1
            elif guess > 0.0:  # crossed, but not cleanly: locate it
                x0, xd0 = F[(R_MX + X0 * NC + l) * LANES + m], F[(R_MX + XD0 * NC + l) * LANES + m]
                fl, _ = _crossing_outlined(x0, xd0, x1, xd1, hs, mode, _region(x1, b), b, 0.0)
                if fl < frac:
                    frac, which = fl, l
        n_cand = kept
    I[I_NCAND * LANES + m] = n_cand
    return frac, which


@_inline
def _kick(F, I, m, c, sigma):
    """kernel._switch_kick on lane m: the correction for switching the mesh of its contact change c from its
    mode to the new one, sigma after its crossing (the start's excitation, the step end's mesh state)."""
    l = I[(I_CAND + c) * LANES + m]
    old, new = I[(I_MODE + l) * LANES + m], I[(I_CAND + NM + c) * LANES + m]
    kappa = F[(R_EX + (START * NEX + KAP) * NM + l) * LANES + m]
    dkappa = F[(R_EX + (START * NEX + KD) * NM + l) * LANES + m]
    xd, xdd = F[(R_MX + XD1 * NC + l) * LANES + m], F[(R_MX + XDD1 * NC + l) * LANES + m]
    dact = (1.0 if new != 0 else 0.0) - (1.0 if old != 0 else 0.0)
    xdc = xd - xdd * sigma
    kc = kappa - dkappa * sigma
    fdd = xdd + 2.0 * xdc * dkappa / kc
    s2 = sigma * sigma
    s3 = s2 * sigma
    c = kc * dact
    cg = c * (xdc * s2 * 0.5 + fdd * s3 / 6.0)
    cd = c * xdc * s3 / 6.0
    cu = c * (xdc * s3 / 6.0 + fdd * s2 * s2 / 24.0)
    cud = c * xdc * s2 * s2 / 24.0
    for q in range(NBOD):
        direction, damping = F[(R_KDIR + l * NBOD + q) * LANES + m], F[(R_KDAMP + l * NBOD + q) * LANES + m]
        F[(R_W + W_V * NBOD + q) * LANES + m] += cg * direction + cd * damping
        F[(R_W + W_U * NBOD + q) * LANES + m] += cu * direction + cud * damping


@_inline
def _report_gap(F, I, m, hs):
    """kernel._report_gap: time from the end of a step of hs to the lane's next sample or Poincare event."""
    t_end = F[R_TAU * LANES + m] + hs
    next_sample = (I[I_SAMPLE * LANES + m] + 1) * F[R_DTAU * LANES + m]
    if next_sample - t_end <= 1e-12 * (1.0 + t_end):
        next_sample += F[R_DTAU * LANES + m]
    gap_ev = (TWO_PI - F[R_PHASE * LANES + m]) / F[R_OMEGA * LANES + m]
    if gap_ev <= 1e-12:
        gap_ev += TWO_PI / F[R_OMEGA * LANES + m]
    return min(next_sample - t_end, gap_ev)


@_inline
def _switch_at_end(F, I, m, hs, splits, max_splits):
    """kernel._switch_at_end for lane m, after its step was accepted: switch the changes found at its end,
    with the correcting kicks; early ones kept as pending, the state before them in W_EARLY_U, W_EARLY_V."""
    b = F[R_B * LANES + m]
    if splits >= max_splits:  # the cuts ran out: take the modes the step ends in
        I[I_NCAND * LANES + m] = 0
        I[I_PRE_OK * LANES + m] = 0
        for l in range(NM):
            _set_mode(F, I, m, l, _region(F[(R_MX + X1 * NC + l) * LANES + m], b))
    n_cand = I[I_NCAND * LANES + m]
    for c in range(n_cand):
        if F[(R_SIG + c) * LANES + m] >= 0.0:
            _kick(F, I, m, c, F[(R_SIG + c) * LANES + m])
            I[(I_COUNT + C_KICKS) * LANES + m] += 1
    report_gap = _report_gap(F, I, m, hs) if n_cand > 0 else 0.0
    for c in range(n_cand):
        l, sig = I[(I_CAND + c) * LANES + m], F[(R_SIG + c) * LANES + m]
        if sig < 0.0 and -sig >= report_gap:
            I[(I_CAND + NM + c) * LANES + m] = I[(I_MODE + l) * LANES + m]  # not now
        elif sig < 0.0:
            if not I[I_EARLY * LANES + m]:
                I[I_EARLY * LANES + m] = 1
                for q in range(2 * NBOD):  # W_U, W_V into W_EARLY_U, W_EARLY_V
                    F[(R_W + W_EARLY_U * NBOD + q) * LANES + m] = F[(R_W + W_U * NBOD + q) * LANES + m]
            p = I[I_PENDING * LANES + m]
            I[(I_PENDING + 1 + p) * LANES + m], I[(I_PENDING + 1 + NM + p) * LANES + m] = l, I[(I_MODE + l) * LANES + m]
            I[I_PENDING * LANES + m] = p + 1
            _kick(F, I, m, c, sig)
            I[(I_COUNT + C_KICKS) * LANES + m] += 1
    for c in range(n_cand):
        l = I[(I_CAND + c) * LANES + m]
        _set_mode(F, I, m, l, I[(I_CAND + NM + c) * LANES + m])
        _fill_frozen_mesh(F, m, START, l)


@_inline
def _decide(F, I, m, max_splits):
    """After lane m's trial (kernel._located_step's end): accept it, redo it shorter up to a located contact
    change (state S_REDO), or switch a graze at the start in place; R_ACCEPT set for the accept pass."""
    hs = F[R_HS * LANES + m]
    I[(I_COUNT + C_TRIALS) * LANES + m] += 1
    I[I_NCAND * LANES + m] = 0
    outcome = O_ACCEPT
    splits = I[I_SPLITS * LANES + m]
    if splits < max_splits:
        frac, which = _changes_at_end(F, I, m, hs)
        if which >= 0:
            I[I_SPLITS * LANES + m] = splits + 1
            I[(I_COUNT + C_CROSSINGS) * LANES + m] += 1
            if frac * hs <= 1e-12 * (1.0 + hs):  # the crossing is at the start: switch in place
                outcome = O_GRAZE
                I[I_GRAZE * LANES + m] = which
            else:
                outcome = O_NONE
                F[R_HS * LANES + m] = frac * hs
                I[I_STATE * LANES + m] = S_REDO
    I[I_OUTCOME * LANES + m] = outcome
    F[R_ACCEPT * LANES + m] = 1.0 if outcome == O_ACCEPT else 0.0


@_jit
def _report(F, m, early, x, xd):
    """Lane m's xbar and dxbar/dtau now (the state before any early kick) into x, xd."""
    r = W_EARLY_U if early else W_U
    _mesh_state(F, m, m + 1, r, r + 1, START, XR, XDR)
    for l in range(NC):
        x[l] = F[(R_MX + XR * NC + l) * LANES + m]
        xd[l] = F[(R_MX + XDR * NC + l) * LANES + m]


@_inline
def _event(F, I, m, out):
    """Lane m at a stage-1 phase of exactly 2 pi k: record its Poincare event (kernel._poincare_event)."""
    ev_tau, ev_x, ev_xd = out[6], out[7], out[8]
    I[I_PRE_OK * LANES + m] = 0
    F[R_PHASE * LANES + m] = 0.0  # exactly 2 pi k: the section does not drift
    I[I_TURNS * LANES + m] += 1
    F[(R_CS + C0 * NST) * LANES + m] = 1.0
    F[(R_CS + S0 * NST) * LANES + m] = 0.0
    _start_excitation(F, I, m)
    n_ev, lane = I[I_NEV * LANES + m], I[I_LANE * LANES + m]
    if n_ev >= ev_tau.shape[1]:
        I[I_STATUS * LANES + m] = STATUS_EVENT_OVERFLOW
        return
    ev_tau[lane, n_ev] = F[R_TAU * LANES + m]
    _report(F, m, I[I_EARLY * LANES + m], ev_x[lane, n_ev], ev_xd[lane, n_ev])
    I[I_NEV * LANES + m] = n_ev + 1


@_inline
def _end_sample(F, I, m, n_samples, divergence_limit, out):
    """Lane m at the end of a sample interval (kernel._integrate_sample's end and _write_sample): wrap the
    phases, resynchronise, write the sample. False where the lane stops: its samples done, or diverged."""
    out_tau, out_x, out_xd, out_phase, out_cs, out_turns = out[0], out[1], out[2], out[3], out[4], out[5]
    si = I[I_SAMPLE * LANES + m] + 1
    I[I_SAMPLE * LANES + m] = si
    F[R_TAU * LANES + m] = si * F[R_DTAU * LANES + m]
    for n in range(NST):
        if F[(R_PHASE + n) * LANES + m] >= TWO_PI:
            whole = math.floor(F[(R_PHASE + n) * LANES + m] / TWO_PI)
            F[(R_PHASE + n) * LANES + m] -= TWO_PI * whole
            I[(I_TURNS + n) * LANES + m] += int(whole)
    if si & (RESYNC_SAMPLES - 1) == 0:  # by sample index: call splits do not matter
        I[I_PRE_OK * LANES + m] = 0
        for n in range(NST):
            F[(R_CS + C0 * NST + n) * LANES + m] = math.cos(F[(R_PHASE + n) * LANES + m])
            F[(R_CS + S0 * NST + n) * LANES + m] = math.sin(F[(R_PHASE + n) * LANES + m])
        _start_excitation(F, I, m)
    k, lane = I[I_K * LANES + m], I[I_LANE * LANES + m]
    out_tau[lane, k] = F[R_TAU * LANES + m]
    for n in range(NST):
        out_phase[lane, k, n] = F[(R_PHASE + n) * LANES + m]
        out_cs[0, lane, k, n] = F[(R_CS + C0 * NST + n) * LANES + m]
        out_cs[1, lane, k, n] = F[(R_CS + S0 * NST + n) * LANES + m]
        out_turns[lane, k, n] = I[(I_TURNS + n) * LANES + m]
    x, xd = out_x[lane, k], out_xd[lane, k]
    _report(F, m, I[I_EARLY * LANES + m], x, xd)
    I[I_K * LANES + m] = k + 1
    I[I_DONE * LANES + m] = k + 1
    for l in range(NC):
        if not (abs(x[l]) <= divergence_limit and abs(xd[l]) <= divergence_limit):
            I[I_STATUS * LANES + m] = STATUS_DIVERGED
            I[I_STATE * LANES + m] = S_DIVERGED
            return False
    if k + 1 == n_samples:
        I[I_STATE * LANES + m] = S_READY
        return False
    I[I_J * LANES + m] = 0
    return True


@_inline
def _reach_target(F, I, m, out):
    """Lane m at its target: a Poincare event is recorded, a nominal step boundary counted."""
    F[R_TAU * LANES + m] = F[R_TARGET * LANES + m]
    if I[I_EVENT * LANES + m]:
        _event(F, I, m, out)
    else:
        I[I_J * LANES + m] += 1


@_inline
def _seek(F, I, m, at, n_samples, sub_steps, divergence_limit, out):
    """Lane m's control from `at` (kernel._integrate_sample and the top of _integrate_to) until it needs a
    trial step from a new start (state S_START) or stops (its samples done, or diverged)."""
    while True:
        if at == AT_TARGET:
            j = I[I_J * LANES + m]
            if j >= sub_steps:
                if not _end_sample(F, I, m, n_samples, divergence_limit, out):
                    return
                continue
            h_nom, dtau, si = F[R_HNOM * LANES + m], F[R_DTAU * LANES + m], I[I_SAMPLE * LANES + m]
            base = si * dtau  # rounded before the sum, as in the kernel (where it is computed once per sample)
            target = mul_add(float(j + 1), h_nom, base) if j + 1 < sub_steps else (si + 1) * dtau
            t_ev = F[R_TAU * LANES + m] + (TWO_PI - F[R_PHASE * LANES + m]) / F[R_OMEGA * LANES + m]
            is_event = t_ev <= target
            I[I_EVENT * LANES + m] = is_event
            F[R_TARGET * LANES + m] = t_ev if is_event else target
            I[I_SPLITS * LANES + m] = 0
            at = AT_ITER
        target = F[R_TARGET * LANES + m]
        h = target - F[R_TAU * LANES + m]
        if h <= 1e-13 * (1.0 + abs(target)):
            _reach_target(F, I, m, out)
            at = AT_TARGET
            continue
        h_nom = F[R_HNOM * LANES + m]
        if abs(h - h_nom) <= 1e-12 * h_nom:  # the nominal step, up to round-off in target
            h = h_nom
        F[R_H * LANES + m] = h
        I[I_EARLY * LANES + m] = 0
        I[I_PENDING * LANES + m] = 0
        if not I[I_PRE_OK * LANES + m]:
            _fill_frozen(F, m, m + 1, START)
        I[I_PRE_OK * LANES + m] = 0
        I[I_STATE * LANES + m] = S_START
        return


@_inline
def _finish(F, I, m, config, n_samples, out):
    """Lane m after the accept pass: an accepted step's switches and kicks, or a graze switched in place;
    then on to its next trial."""
    sub_steps, max_splits, divergence_limit = config
    at = AT_ITER
    if I[I_OUTCOME * LANES + m] == O_ACCEPT:
        hs = F[R_HS * LANES + m]
        I[(I_COUNT + C_STEPS) * LANES + m] += 1
        for n in range(NST):
            F[(R_PHASE + n) * LANES + m] += F[(R_OMEGA + n) * LANES + m] * hs
        I[I_PRE_OK * LANES + m] = 1
        _switch_at_end(F, I, m, hs, I[I_SPLITS * LANES + m], max_splits)
        if hs == F[R_H * LANES + m]:
            _reach_target(F, I, m, out)
            at = AT_TARGET
        else:
            F[R_TAU * LANES + m] += hs
    else:
        I[(I_COUNT + C_GRAZES) * LANES + m] += 1
        l = I[I_GRAZE * LANES + m]
        region = _region(F[(R_MX + X1 * NC + l) * LANES + m], F[R_B * LANES + m])
        _set_mode(F, I, m, l, 0 if I[(I_MODE + l) * LANES + m] != 0 else region)
    _seek(F, I, m, at, n_samples, sub_steps, divergence_limit, out)


@_jit
def _begin(F, I, m, config, n_samples, out):
    """Lane m at the start of a call (kernel._begin_call), then on to its first trial."""
    sub_steps, _, divergence_limit = config
    I[I_DONE * LANES + m] = 0
    I[I_NEV * LANES + m] = 0
    I[I_STATUS * LANES + m] = STATUS_OK
    if I[I_STATE * LANES + m] >= S_DIVERGED:
        return
    h_nom = F[R_DTAU * LANES + m] / sub_steps
    F[R_HNOM * LANES + m] = h_nom
    for n in range(NST):
        F[(R_CS + ROT_C * NST + n) * LANES + m] = math.cos(0.5 * F[(R_OMEGA + n) * LANES + m] * h_nom)
        F[(R_CS + ROT_S * NST + n) * LANES + m] = math.sin(0.5 * F[(R_OMEGA + n) * LANES + m] * h_nom)
    I[I_FAULTY * LANES + m] = 0
    for l in range(NM):
        if F[(R_FAULT + F_PERIOD * NM + l) * LANES + m] != 0.0:
            I[I_FAULTY * LANES + m] = 1
    I[I_PRE_OK * LANES + m] = 0
    I[I_EARLY * LANES + m] = 0
    I[I_NCAND * LANES + m] = 0
    I[I_K * LANES + m] = 0
    if I[I_EX_VALID * LANES + m] == 0:  # otherwise the start's excitation is the last call's end
        _start_excitation(F, I, m)
        I[I_EX_VALID * LANES + m] = 1
    I[I_STATE * LANES + m] = S_READY
    if n_samples > 0:
        I[I_J * LANES + m] = 0
        _seek(F, I, m, AT_TARGET, n_samples, sub_steps, divergence_limit, out)


@_jit
def _run_group(F, I, config, n_samples, out):
    """One group's lanes through n_samples samples, in rounds of one trial step per lane that needs one."""
    max_splits = config[1]
    for m in range(LANES):
        _begin(F, I, m, config, n_samples, out)
    while True:
        busy = False
        for m in range(LANES):
            busy = busy or I[I_STATE * LANES + m] <= S_REDO
        if not busy:
            return
        for m in range(LANES):
            I[(I_COUNT + C_ROUNDS) * LANES + m] += 1
        _start_pass(F)
        for m in range(LANES):
            if I[I_STATE * LANES + m] <= S_REDO:
                _predict(F, I, m)
        _trial_pass(F, I)
        for m in range(LANES):
            F[R_ACCEPT * LANES + m] = 0.0
            I[I_OUTCOME * LANES + m] = O_NONE
            if I[I_STATE * LANES + m] <= S_REDO:
                _decide(F, I, m, max_splits)
        _accept_pass(F)
        for m in range(LANES):
            if I[I_OUTCOME * LANES + m] != O_NONE:
                _finish(F, I, m, config, n_samples, out)


@_jit
def advance(n_samples, lanes, ilanes, config, out):
    """Integrate n_samples samples of every lane; see the module docstring for the arguments."""
    for g in range(lanes.shape[0]):
        for m in range(LANES):
            ilanes[g, I_LANE * LANES + m] = g * LANES + m
        _run_group(lanes[g], ilanes[g], config, n_samples, out)


# ---------------------------------------------------------------- the stepper's view of the rows

#: name -> (integer rows?, first row, shape) of the per-lane quantities a stepper reads and writes
FIELDS = {
    "u": (False, R_W + W_U * NBOD, (NBOD,)), "v": (False, R_W + W_V * NBOD, (NBOD,)),
    "early_u": (False, R_W + W_EARLY_U * NBOD, (NBOD,)), "early_v": (False, R_W + W_EARLY_V * NBOD, (NBOD,)),
    "ex_start": (False, R_EX + START * NEX * NM, (NEX, NM)), "phase": (False, R_PHASE, (NST,)),
    "cos": (False, R_CS + C0 * NST, (NST,)), "sin": (False, R_CS + S0 * NST, (NST,)),
    "act": (False, R_ACT, (NM,)), "off": (False, R_OFF, (NM,)), "tau": (False, R_TAU, ()),
    "dtau_sample": (False, R_DTAU, ()), "backlash": (False, R_B, ()), "window": (False, R_WINDOW, ()),
    "mesh": (False, R_MESH, (6, NM)), "omega": (False, R_OMEGA, (NST,)), "minv": (False, R_MINV, (NBOD,)),
    "acc0": (False, R_ACC0, (NBOD,)), "shaft": (False, R_SHAFT, (2, NST - 1)), "fault": (False, R_FAULT, (5, NM)),
    "kick_dir": (False, R_KDIR, (NM, NBOD)), "kick_damp": (False, R_KDAMP, (NM, NBOD)),
    "turns": (True, I_TURNS, (NST,)), "mode": (True, I_MODE, (NM,)), "pending": (True, I_PENDING, (1 + 2 * NM,)),
    "counters": (True, I_COUNT, (6,)), "state": (True, I_STATE, ()), "sample_index": (True, I_SAMPLE, ()),
    "done": (True, I_DONE, ()), "events": (True, I_NEV, ()), "status": (True, I_STATUS, ()),
    "ex_valid": (True, I_EX_VALID, ()),
}


def empty_lanes(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Float and integer rows for count lanes (groups of LANES; the lanes beyond count are padding)."""
    groups = -(-count // LANES)
    ilanes = np.zeros((groups, I_ROWS * LANES), dtype=np.int64)
    ilanes.reshape(groups, I_ROWS, LANES)[:, I_STATE] = S_PAD
    return np.zeros((groups, F_ROWS * LANES)), ilanes


def lane_field(lanes: tuple[np.ndarray, np.ndarray], lane: int, name: str) -> np.ndarray:
    """A view of one lane's quantity (see FIELDS): read it, or assign to it with [...] = value."""
    integer, row, shape = FIELDS[name]
    rows = lanes[1] if integer else lanes[0]
    size = int(np.prod(shape, dtype=np.int64))
    view = rows.reshape(rows.shape[0], -1, LANES)[lane // LANES, row : row + size, lane % LANES]
    return view.reshape(shape)
