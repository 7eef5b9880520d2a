"""Compiled kernel of the gear-train model: RK4 with located backlash contact changes (numba).

The train is planetary stages in series, each with a sun, N planets and a carrier (ring fixed),
carrier n driving sun n + 1 through a shaft. This module is compiled for one structure, ``PLANETS``
(planets per stage, the shipped presets' (3, 4)); :mod:`.structures` writes a copy of this file with
another ``PLANETS`` line for any other train. With the structure a compile-time constant, every loop
over a stage's bodies and meshes has a constant trip count and constant offsets: the compiler unrolls
it and keeps the stage's sun, carrier and mesh forces in registers.

Layout. Bodies of stage n are [sun, planet 1..N, carrier] from ``BODY_OFFSET[n]``; its meshes
[sun-planet 1..N, ring-planet 1..N] from ``MESH_OFFSET[n]``; the reported coordinates are the NM
meshes, then the NST - 1 shafts (u_c(n) - u_s(n+1)). All quantities are dimensionless (tau = w_d t,
ubar = u / b_c). A contact mode is -1 (negative flank in contact), 0 (inside the clearance) or +1.

Contact scheme (METHOD_LOCATE). The right-hand side uses the frozen mode of each mesh, a smooth
function, and every mode change happens at a step boundary: a step ends early where the quadratic
Taylor prediction of a mesh leaves its mode in the step; at the end of a step, a mesh that crossed
its bound within ``window`` ago, or will within ``window``, is switched there with the correcting kick
of :func:`_switch_kick`; any other change (grazing, a missed prediction) is located by safeguarded
Newton on the step's cubic Hermite interpolant and the step redone up to it. This keeps RK4's fourth
order across the backlash kinks. METHOD_PLAIN evaluates g(x) at every stage, as plain RK4 does
(second order at the kinks).

Contract with the stepper
-------------------------
``advance(n_samples, state, model, config, work, out, counters, pending)`` integrates n_samples
output samples from ``state`` and returns ``(done, events, status)``:

- status STATUS_OK: ``done == n_samples``. STATUS_DIVERGED: sample ``done - 1`` left the divergence
  limit, the call stopped there. STATUS_EVENT_OVERFLOW: more Poincare events than ``out`` holds.
- A call changes every array of ``state`` (the state after the last sample), ``work`` (scratch; the
  excitation of the start, ``ex[flags[F_START]]``, carries over to the next call while
  ``flags[F_EX_VALID]`` is 1: the stepper sets it to 0 whenever it changes a phase, the state or the
  excitation), ``out``, ``counters`` (added to) and ``pending``.
- Pending switches: a switch made ahead of its crossing (within the window) in the call's last step
  has its kick computed with the dynamics of this call. ``pending[0]`` counts them, ``pending[1:1+NM]``
  names the meshes and ``pending[1+NM:]`` their modes before; ``work[W][W_EARLY_U]`` and
  ``[W_EARLY_V]`` hold the state before those kicks. A stepper that changes the dynamics between calls
  restores that state and those modes (MeshStepper._take_back_early); otherwise it ignores them.
- ``model`` and ``config`` are read only. Splitting a run into calls of any size gives bit-identical
  results, as long as nothing else changes between calls.

The argument groups (tuples; their fields in order):

state   tau float[1] (the time, exactly sample_index * dtau_sample between calls), sample_index
        int[1], u float[NBOD], v float[NBOD] (body displacements and velocities), phase float[NST]
        (stage mesh phases in [0, 2 pi)), c, s float[NST] (their cosines and sines, advanced by
        rotation between resynchronisations), turns int[NST] (whole mesh cycles), mode int[NM], act
        float[NM] (1 in contact, 0 not), off float[NM] (mode * b).
model   mesh float[NM, 6] (columns KM..ZETA), omega float[NST] (stage mesh frequencies), minv
        float[NBOD] (inverse masses), acc0 float[NBOD] (external acceleration, rigid mode removed),
        shaft float[NST-1, 2] (stiffness, damping), fault float[NM, 5] (columns F_PERIOD..F_PHASE),
        kick_dir, kick_damp float[NM, NBOD] (body accelerations of a unit mesh force, and their rate
        through the damping: the switching kick's directions).
config  sub_steps int (steps per sample), dtau_sample float, method int, b float (half clearance),
        window float (switch window, tau), max_splits int (located changes per nominal step before
        the rest is taken as is), divergence_limit float.
work    ex float[3, 5, NM] (excitation at a step's start, middle and end: quantities E..KD), pre
        float[3, 2, NM] (frozen-mode force table: PK, PC), w float[W_ROWS, NBOD] (RK4 rows), mx
        float[6, NC] (mesh state rows X0..XDD1), stage float[8, NST] (phase cos/sin now, at a step's
        middle and end, and of the nominal step's half rotation: rows C0..ROT_S), cand int[2, NM] and cand_sig float[NM]
        (contact changes at a step's end: mesh, new mode, time since the crossing), flags int[NUM_FLAGS].
out     tau float[n], x float[n, NC], xd float[n, NC], phase float[n, NST], cs float[2, n, NST],
        turns int[n, NST], ev_tau float[E], ev_x float[E, NC], ev_xd float[E, NC].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.cpython.unsafe.numbers import trailing_zeros
from numba.extending import intrinsic

#: planets per stage of the train this module is compiled for (structures.py rewrites this line)
PLANETS = (3, 4)

NST = len(PLANETS)
BODY_OFFSET = tuple(sum(p + 2 for p in PLANETS[:n]) for n in range(NST))
MESH_OFFSET = tuple(sum(2 * p for p in PLANETS[:n]) for n in range(NST))
NBOD = sum(p + 2 for p in PLANETS)
NM = 2 * sum(PLANETS)
NC = NM + NST - 1
#: the stage of every mesh
MESH_STAGE = tuple(n for n in range(NST) for _ in range(2 * PLANETS[n]))

TWO_PI = 2.0 * math.pi
START, MID, END = 0, 1, 2
# excitation quantities: ebar, debar/dtau, kappa = k(t)/k_m,sp1, d2ebar/dtau2, dkappa/dtau
E, ED, KAP, EDD, KD = 0, 1, 2, 3, 4
# frozen-mode force table: force = K (A u) + zeta (A v) - C, K = act kappa, C = K (ebar + off) + zeta debar
PK, PC = 0, 1
# mesh table columns: kappa_m, Re/Im of kappa_a e^{i phi_k}, Re/Im of Ebar e^{i phi_e}, zeta
KM, KRE, KIM, PRE, PIM, ZETA = range(6)
# fault table columns: tooth period (0: no fault on this mesh), residue of the faulty tooth, stiffness
# reduction at the pulse peak, extra transmission error at the pulse peak, the mesh's own phase offset
F_PERIOD, F_RESIDUE, F_STIFFNESS, F_ERROR, F_PHASE = range(5)
# rows of work's w: the state, RK4's four stage accelerations, its trial displacement and three trial
# velocities, the step's result, and the state before the last step's early kicks
W_U, W_V, W_K1, W_K2, W_K3, W_K4, W_TU, W_TV2, W_TV3, W_TV4, W_NEW_U, W_NEW_V, W_EARLY_U, W_EARLY_V = range(14)
W_ROWS = 14
# rows of work's mx: mesh displacement and velocity at a step's start and end, accelerations there
X0, XD0, X1, XD1, XDD0, XDD1 = range(6)
# rows of work's stage: cos/sin of the phases now, at the middle and end of the step, and of the nominal
# step's half rotation (the call's c and s live in rows C0, S0)
C0, S0, CM, SM, CE, SE, ROT_C, ROT_S = range(8)
# flags: kept between calls (the start's excitation row is valid; which row, 0 or 2, is the start), then
# per call: pre[start] is valid, mx[X0] is valid, the last step switched early, contact changes found,
# events written, the fault table has a fault
F_EX_VALID, F_START, F_PRE_OK, F_X0_OK, F_EARLY, F_NCAND, F_NEV, F_FAULTY = range(8)
NUM_FLAGS = 8

# the rotated cos/sin of the stage phases are recomputed from the phases every this many samples
# (a power of two: the test is a bit mask)
RESYNC_SAMPLES = 64
assert RESYNC_SAMPLES & (RESYNC_SAMPLES - 1) == 0

# meshes per bit mask of meshes near their bounds (_reach_mask): an int64 holds 63 besides the sign
MASK_BITS = 63

# counter slots
C_STEPS, C_TRIALS, C_CROSSINGS, C_GRAZES, C_KICKS = range(5)
STATUS_OK, STATUS_DIVERGED, STATUS_EVENT_OVERFLOW = 0, 1, 2
# contact handling: plain RK4 on g(x); frozen modes with steps cut at located crossings
METHOD_PLAIN, METHOD_LOCATE = 0, 1

# The reciprocal flag only: it keeps NaN and inf semantics, which the divergence guard relies on. Hot
# helpers are inlined at numba's IR level. The kernel allocates nothing, so it is compiled without numba's
# reference counting (_nrt=False): every array taken out of an argument group would otherwise cost an
# atomic increment and decrement, and those took more time than the arithmetic. No "contract" flag: the
# compiler would fuse multiply-adds where it likes, and batch_kernel.py's vectorised lanes other ones than
# this scalar code; the hot ones are fused by hand instead (mul_add), the same in both.
_FLAGS = {"cache": True, "nogil": True, "fastmath": {"arcp"}}
_jit = nb.njit(_nrt=False, **_FLAGS)
_inline = nb.njit(_nrt=False, inline="always", **_FLAGS)
# the two helpers for the stepper allocate their scratch arrays
_jit_alloc = nb.njit(**_FLAGS)


@intrinsic
def mul_add(typingctx, a, b, c):
    """a b + c as LLVM's fmuladd: one fused multiply-add where the CPU has them (AVX2 machines do), else
    the product rounded before the sum. The choice is the CPU's, not the optimiser's, so the scalar kernel
    and the batch kernel's vectorised lanes round every such site alike. Takes float64 only."""
    if not all(isinstance(t, types.Float) and t.bitwidth == 64 for t in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(double, [double] * 3),
                                            "llvm.fmuladd.f64")
        return builder.call(fn, args)

    return types.float64(types.float64, types.float64, types.float64), codegen


if nb.config.DISABLE_JIT:  # plain Python (debugging): numba's intrinsics have no Python body

    def trailing_zeros(mask):
        return (mask & -mask).bit_length() - 1

    def mul_add(a, b, c):
        return a * b + c


def _outlined(fn):
    """A compiled, not inlined, copy of an inline helper, for the sites where speed does not matter
    (inlining is where most of the compile time goes). With NUMBA_DISABLE_JIT fn is plain Python."""
    return _jit(getattr(fn, "py_func", fn))



# ---------------------------------------------------------------- excitation


@_inline
def excitation(cs, rc, rs, omega, mesh, ex, point, derivs):
    """ex[point] from the stage phase cosines cs[rc] and sines cs[rs]; d2ebar/dtau2 and dkappa/dtau only
    with derivs (predictions and kicks need them at a step's start and end, not the middle)."""
    for n in range(NST):
        cn, sn, wn = cs[rc, n], cs[rs, n], omega[n]
        for l in range(MESH_OFFSET[n], MESH_OFFSET[n] + 2 * PLANETS[n]):
            pre_, pim, kre, kim = mesh[l, PRE], mesh[l, PIM], mesh[l, KRE], mesh[l, KIM]
            e = mul_add(pre_, sn, pim * cn)
            ex[point, E, l] = e
            ex[point, ED, l] = wn * mul_add(pre_, cn, -(pim * sn))
            ex[point, KAP, l] = mul_add(-kim, sn, mul_add(kre, cn, mesh[l, KM]))
            if derivs:
                ex[point, EDD, l] = -wn * wn * e
                ex[point, KD, l] = -wn * mul_add(kre, sn, kim * cn)


@_inline
def apply_faults(ex, point, dt, phase, turns, omega, fault):
    """Local tooth faults on top of ex[point], dt after the phases: while the faulty tooth is in a mesh,
    that mesh's stiffness drops and its transmission error grows by a sin^2 pulse over the tooth's mesh
    cycle (zero, with zero slope, at both ends of the cycle, so the excitation stays smooth).

    The mesh cycle count of mesh l is floor(turns + (phase + omega dt + phi_l) / 2 pi); the faulty tooth
    is in mesh when that count is congruent to the residue modulo the tooth period.
    """
    for l in range(NM):
        period = fault[l, F_PERIOD]
        if period == 0.0:
            continue
        n = MESH_STAGE[l]
        total = turns[n] + (phase[n] + omega[n] * dt + fault[l, F_PHASE]) / TWO_PI
        k = math.floor(total)
        if (k - fault[l, F_RESIDUE]) % period != 0.0:
            continue
        frac = total - k
        sn = math.sin(math.pi * frac)
        pulse = sn * sn
        depth, rise = fault[l, F_STIFFNESS], 0.5 * omega[n] * math.sin(TWO_PI * frac)
        ex[point, KD, l] = ex[point, KD, l] * (1.0 - depth * pulse) - ex[point, KAP, l] * depth * rise
        ex[point, KAP, l] *= 1.0 - depth * pulse
        ex[point, E, l] += fault[l, F_ERROR] * pulse
        ex[point, ED, l] += fault[l, F_ERROR] * rise
        ex[point, EDD, l] += fault[l, F_ERROR] * 0.5 * omega[n] * omega[n] * math.cos(TWO_PI * frac)


@_jit
def excitation_at_phase(cs, phase, turns, model, ex, point, faulty):
    """ex[point] at the present phases (cos cs[C0], sin cs[S0]), tooth faults included when faulty."""
    mesh, omega, _, _, _, fault, _, _ = model
    excitation(cs, C0, S0, omega, mesh, ex, point, True)
    if faulty:
        apply_faults(ex, point, 0.0, phase, turns, omega, fault)


@_inline
def _excite_frozen(cs, rc, rs, omega, mesh, act, off, ex, pre, point, store):
    """The frozen-mode force table pre[point] straight from the phases (what excitation then fill_frozen
    give, in one pass, without faults); with store, ex[point] as well."""
    for n in range(NST):
        cn, sn, wn = cs[rc, n], cs[rs, n], omega[n]
        for l in range(MESH_OFFSET[n], MESH_OFFSET[n] + 2 * PLANETS[n]):
            pre_, pim, kre, kim = mesh[l, PRE], mesh[l, PIM], mesh[l, KRE], mesh[l, KIM]
            e = mul_add(pre_, sn, pim * cn)
            ed = wn * mul_add(pre_, cn, -(pim * sn))
            kap = mul_add(-kim, sn, mul_add(kre, cn, mesh[l, KM]))
            k = act[l] * kap
            pre[point, PK, l] = k
            pre[point, PC, l] = mul_add(k, e + off[l], mesh[l, ZETA] * ed)
            if store:
                ex[point, E, l] = e
                ex[point, ED, l] = ed
                ex[point, KAP, l] = kap
                ex[point, EDD, l] = -wn * wn * e
                ex[point, KD, l] = -wn * mul_add(kre, sn, kim * cn)


@_inline
def _rotate(h, h_nom, omega, cs):
    """Phase cos/sin at the middle and end of a step of size h."""
    for n in range(NST):
        if h == h_nom:
            rc, rs = cs[ROT_C, n], cs[ROT_S, n]
        else:
            rc, rs = math.cos(0.5 * omega[n] * h), math.sin(0.5 * omega[n] * h)
        cs[CM, n] = mul_add(cs[C0, n], rc, -(cs[S0, n] * rs))
        cs[SM, n] = mul_add(cs[S0, n], rc, cs[C0, n] * rs)
        cs[CE, n] = mul_add(cs[CM, n], rc, -(cs[SM, n] * rs))
        cs[SE, n] = mul_add(cs[SM, n], rc, cs[CM, n] * rs)


@_inline
def _prepare(h, h_nom, phase, turns, model, ex, cs, pe, faulty):
    """Phase cos/sin at the middle and end of a step of size h, and ex there (the end in row pe)."""
    mesh, omega, _, _, _, fault, _, _ = model
    _rotate(h, h_nom, omega, cs)
    excitation(cs, CM, SM, omega, mesh, ex, MID, False)
    excitation(cs, CE, SE, omega, mesh, ex, pe, True)
    if faulty:
        apply_faults(ex, MID, 0.5 * h, phase, turns, omega, fault)
        apply_faults(ex, pe, h, phase, turns, omega, fault)


# ---------------------------------------------------------------- right-hand sides


@_inline
def backlash_g(x, b):
    """g(x) of MODEL.md Eq. 7: x - b beyond b, x + b below -b, 0 inside the clearance."""
    return x - max(-b, min(b, x))


@_inline
def fill_frozen(ex, point, act, off, mesh, pre):
    """pre[point] for the frozen contact modes: K = act kappa, C = K (ebar + off) + zeta debar."""
    for l in range(NM):
        fill_frozen_mesh(ex, point, l, act, off, mesh, pre)


@_inline
def fill_frozen_mesh(ex, point, l, act, off, mesh, pre):
    """fill_frozen for mesh l alone (also after its mode switched)."""
    k = act[l] * ex[point, KAP, l]
    pre[point, PK, l] = k
    pre[point, PC, l] = mul_add(k, ex[point, E, l] + off[l], mesh[l, ZETA] * ex[point, ED, l])


@_inline
def _shaft_forces(w, ru, rv, ra, minv, shaft):
    """The shafts' forces (carrier n on sun n + 1) added to the accelerations w[ra]."""
    for j in range(NST - 1):
        cb = BODY_OFFSET[j] + PLANETS[j] + 1
        sb = BODY_OFFSET[j + 1]
        f = mul_add(shaft[j, 0], w[ru, cb] - w[ru, sb], shaft[j, 1] * (w[rv, cb] - w[rv, sb]))
        w[ra, cb] = mul_add(-minv[cb], f, w[ra, cb])
        w[ra, sb] = mul_add(minv[sb], f, w[ra, sb])


@_inline
def rhs_frozen(w, ru, rv, ra, pre, point, model):
    """Accelerations d2ubar/dtau2 into w[ra] at displacements w[ru], velocities w[rv], from the frozen
    contact modes' force table pre[point]; the stage's sun and carrier stay in registers."""
    mesh, _, minv, acc0, shaft, _, _, _ = model
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        us, uc, vs, vc = w[ru, sb], w[ru, cb], w[rv, sb], w[rv, cb]
        fsum_s = 0.0
        fsum_c = 0.0
        for i in range(npl):
            p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
            up, vp = w[ru, p], w[rv, p]
            fs = mul_add(pre[point, PK, ls], us - up - uc, mesh[ls, ZETA] * (vs - vp - vc)) - pre[point, PC, ls]
            fr = mul_add(pre[point, PK, lr], up - uc, mesh[lr, ZETA] * (vp - vc)) - pre[point, PC, lr]
            fsum_s += fs
            fsum_c += fs + fr
            w[ra, p] = mul_add(minv[p], fs - fr, acc0[p])
        w[ra, sb] = mul_add(-minv[sb], fsum_s, acc0[sb])
        w[ra, cb] = mul_add(minv[cb], fsum_c, acc0[cb])
    _shaft_forces(w, ru, rv, ra, minv, shaft)


@_inline
def rhs_plain(w, ru, rv, ra, ex, point, model, b):
    """rhs_frozen's accelerations with g(x) evaluated instead of frozen modes, as plain RK4 does."""
    mesh, _, minv, acc0, shaft, _, _, _ = model
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        us, uc, vs, vc = w[ru, sb], w[ru, cb], w[rv, sb], w[rv, cb]
        fsum_s = 0.0
        fsum_c = 0.0
        for i in range(npl):
            p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
            up, vp = w[ru, p], w[rv, p]
            xs = us - up - uc - ex[point, E, ls]
            xr = up - uc - ex[point, E, lr]
            fs = ex[point, KAP, ls] * backlash_g(xs, b) + mesh[ls, ZETA] * (vs - vp - vc - ex[point, ED, ls])
            fr = ex[point, KAP, lr] * backlash_g(xr, b) + mesh[lr, ZETA] * (vp - vc - ex[point, ED, lr])
            fsum_s += fs
            fsum_c += fs + fr
            w[ra, p] = acc0[p] + minv[p] * (fs - fr)
        w[ra, sb] = acc0[sb] - minv[sb] * fsum_s
        w[ra, cb] = acc0[cb] + minv[cb] * fsum_c
    _shaft_forces(w, ru, rv, ra, minv, shaft)


@_inline
def _rhs(w, ru, rv, ra, ex, pre, point, model, b, locate):
    if locate:
        rhs_frozen(w, ru, rv, ra, pre, point, model)
    else:
        rhs_plain(w, ru, rv, ra, ex, point, model, b)


@_inline
def rk4(h, w, ex, pre, ps, pe, model, b, locate, have_k1):
    """One RK4 step from w[W_U], w[W_V] into w[W_NEW_U], w[W_NEW_V]; ex (and with locate, pre) must hold
    rows ps (start), MID and pe (end). With have_k1, w[W_K1] already holds the start's accelerations."""
    hh = 0.5 * h
    if not have_k1:
        _rhs(w, W_U, W_V, W_K1, ex, pre, ps, model, b, locate)
    for j in range(NBOD):
        w[W_TU, j] = mul_add(hh, w[W_V, j], w[W_U, j])
        w[W_TV2, j] = mul_add(hh, w[W_K1, j], w[W_V, j])
    _rhs(w, W_TU, W_TV2, W_K2, ex, pre, MID, model, b, locate)
    for j in range(NBOD):
        w[W_TU, j] = mul_add(hh, w[W_TV2, j], w[W_U, j])
        w[W_TV3, j] = mul_add(hh, w[W_K2, j], w[W_V, j])
    _rhs(w, W_TU, W_TV3, W_K3, ex, pre, MID, model, b, locate)
    for j in range(NBOD):
        w[W_TU, j] = mul_add(h, w[W_TV3, j], w[W_U, j])
        w[W_TV4, j] = mul_add(h, w[W_K3, j], w[W_V, j])
    _rhs(w, W_TU, W_TV4, W_K4, ex, pre, pe, model, b, locate)
    h6 = h / 6.0
    for j in range(NBOD):
        w[W_NEW_U, j] = mul_add(h6, w[W_V, j] + 2.0 * w[W_TV2, j] + 2.0 * w[W_TV3, j] + w[W_TV4, j], w[W_U, j])
        w[W_NEW_V, j] = mul_add(h6, w[W_K1, j] + 2.0 * w[W_K2, j] + 2.0 * w[W_K3, j] + w[W_K4, j], w[W_V, j])


@_inline
def mesh_state(w, ru, rv, ex, point, x, rx, xd, rxd):
    """xbar = A ubar - ebar and its tau-derivative at displacements w[ru], velocities w[rv], all
    coordinates, into the rows x[rx], xd[rxd]."""
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        us, uc, vs, vc = w[ru, sb], w[ru, cb], w[rv, sb], w[rv, cb]
        for i in range(npl):
            p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
            up, vp = w[ru, p], w[rv, p]
            x[rx, ls] = us - up - uc - ex[point, E, ls]
            xd[rxd, ls] = vs - vp - vc - ex[point, ED, ls]
            x[rx, lr] = up - uc - ex[point, E, lr]
            xd[rxd, lr] = vp - vc - ex[point, ED, lr]
    for j in range(NST - 1):
        cb = BODY_OFFSET[j] + PLANETS[j] + 1
        sb = BODY_OFFSET[j + 1]
        x[rx, NM + j] = w[ru, cb] - w[ru, sb]
        xd[rxd, NM + j] = w[rv, cb] - w[rv, sb]


@_inline
def mesh_accel(w, ra, ex, point, mx, rxdd):
    """d2xbar/dtau2 of the meshes from the body accelerations w[ra], into mx[rxdd]."""
    for n in range(NST):
        sb = BODY_OFFSET[n]
        npl = PLANETS[n]
        cb = sb + npl + 1
        m0 = MESH_OFFSET[n]
        for i in range(npl):
            p, ls, lr = sb + 1 + i, m0 + i, m0 + npl + i
            mx[rxdd, ls] = w[ra, sb] - w[ra, p] - w[ra, cb] - ex[point, EDD, ls]
            mx[rxdd, lr] = w[ra, p] - w[ra, cb] - ex[point, EDD, lr]

# ---------------------------------------------------------------- contact changes


@_inline
def _crossing(x0, d0, x1, d1, h, m_old, m_new, b, lo):
    """(fraction of the step, next mode) where a mesh leaves mode m_old, searched in [lo, 1]."""
    if m_old == 0:
        bound = b if m_new > 0 else -b
        nxt = 1 if m_new > 0 else -1
        direction = -1.0 if m_new > 0 else 1.0  # >= 0 while inside the clearance
    else:
        bound = m_old * b
        nxt = 0
        direction = float(m_old)  # >= 0 while in contact
    # phi(theta) = direction * (p(theta) - bound) on the cubic p = a0 + a1 t + a2 t^2 + a3 t^3;
    # phi >= 0 before the crossing. Safeguarded Newton from the secant guess.
    a0 = direction * (x0 - bound)
    a1 = direction * h * d0
    a2 = direction * (3.0 * (x1 - x0) - h * (2.0 * d0 + d1))
    a3 = direction * (2.0 * (x0 - x1) + h * (d0 + d1))
    hi = 1.0
    f_lo = a0 + lo * (a1 + lo * (a2 + lo * a3))
    f_hi = a0 + a1 + a2 + a3
    f_lo = max(f_lo, 0.0)
    t = lo + (hi - lo) * f_lo / (f_lo - f_hi) if f_lo - f_hi > 0.0 else hi
    for _ in range(30):
        f = a0 + t * (a1 + t * (a2 + t * a3))
        if f >= 0.0:
            lo = t
        else:
            hi = t
        if hi - lo <= 1e-12:
            break
        df = a1 + t * (2.0 * a2 + 3.0 * t * a3)
        t_new = t - f / df if df != 0.0 else 0.5 * (lo + hi)
        if not (lo < t_new < hi):
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) <= 1e-13:  # converged: the root itself, not the bracket's end
            return min(max(t_new, lo), hi), nxt
        t = t_new
    return hi, nxt


@_inline
def _first_root(f0, f1, f2, t_max):
    """Earliest t in (0, t_max) where f0 + f1 t + f2 t^2 falls below 0, f0 >= 0 (t_max if none)."""
    if f0 + t_max * (f1 + t_max * f2) >= 0.0 and not (f2 > 0.0 and -f1 < 2.0 * f2 * t_max and f1 < 0.0):
        return t_max  # positive at the end, and no minimum inside the step
    if f2 == 0.0:
        return -f0 / f1 if f1 < 0.0 else t_max
    disc = f1 * f1 - 4.0 * f2 * f0
    if disc < 0.0:
        return t_max
    sq = math.sqrt(disc)
    # the two roots, computed without cancellation
    qq = -0.5 * (f1 - sq) if f1 < 0.0 else -0.5 * (f1 + sq)
    r1 = qq / f2
    r2 = f0 / qq if qq != 0.0 else t_max
    t = t_max
    if 0.0 < r1 < t:
        t = r1
    if 0.0 < r2 < t:
        t = r2
    return t


@_inline
def _predicted_exit(x, xd, xdd, m, b, t_max):
    """When the quadratic Taylor prediction of a mesh leaves contact mode m (t_max if not in the step)."""
    if m == 0:
        t = _first_root(max(b - x, 0.0), -xd, -0.5 * xdd, t_max)
        return _first_root(max(x + b, 0.0), xd, 0.5 * xdd, t)
    d = float(m)
    return _first_root(max(d * (x - m * b), 0.0), d * xd, 0.5 * d * xdd, t_max)


@_inline
def _gap(x, m, b):
    """Distance of a mesh from leaving contact mode m (negative: it has left)."""
    if m == 0:
        return b - abs(x)
    return m * x - b


@_inline
def _within(x, m, b, reach):
    """_gap(x, m, b) <= reach, rounded alike, without a branch: each mode's test is evaluated and the
    mesh's kept by bit logic (-1.0 x is -x exactly), so that a loop over meshes or lanes vectorises."""
    return ((m == 0) & (b - abs(x) <= reach)) | ((m > 0) & (x - b <= reach)) | ((m < 0) & (-x - b <= reach))


@_inline
def _exit(x, xd, m, b, window):
    """Contact change of one mesh at the end of a step: (new mode, sigma).

    sigma is the signed time since the mesh crossed its bound, by linear extrapolation: positive if
    it crossed sigma ago, negative if it will cross in -sigma. New mode m: no change within the
    window. New mode 2: it crossed more than the window ago, or jumped the whole clearance (locate
    it). A mesh just beyond its bound but moving back in is the residue of a switch made early,
    within the window, as this function allows: it stays in mode m.
    """
    if m == 0:
        if x > b:
            if xd > 0.0:
                return (1, (x - b) / xd) if x - b <= xd * window else (2, 0.0)
            return (0, 0.0) if x - b <= -xd * window else (2, 0.0)
        if x < -b:
            if xd < 0.0:
                return (-1, (x + b) / xd) if -b - x <= -xd * window else (2, 0.0)
            return (0, 0.0) if -b - x <= xd * window else (2, 0.0)
        if xd > 0.0 and b - x <= xd * window:
            return 1, (x - b) / xd
        if xd < 0.0 and x + b <= -xd * window:
            return -1, (x + b) / xd
        return 0, 0.0
    d = float(m)
    gap = d * x - b  # >= 0 while in contact
    rate = d * xd  # d gap / dtau
    if gap < 0.0:
        if rate < 0.0:
            return (0, gap / rate) if -gap <= -rate * window and gap >= -2.0 * b else (2, 0.0)
        return (m, 0.0) if -gap <= rate * window else (2, 0.0)
    if rate < 0.0 and gap <= -rate * window:
        return 0, gap / rate
    return m, 0.0


@_inline
def _switch_kick(l, old, new, kappa, dkappa, xd, xdd, sigma, kick_dir, kick_damp, w):
    """Correct the state for switching mesh l from mode old to new at the end of a step, sigma (tau)
    after its crossing (sigma < 0: before it). x, xd, xdd: the mesh at the step's end, old mode.

    Near the crossing t_c the mesh force of the new mode differs from the old one's by
    kappa(t) dact (x(t) - bound), dact = new - old contact factor, x(t) - bound = x'_c r + x''_c r^2 / 2,
    r = t - t_c; with kappa(t) = kappa_c + kappa' r that is kappa_c dact (x'_c r + f''_c r^2 / 2),
    f''_c = x''_c + 2 x'_c kappa' / kappa_c (kappa, kappa': at the step's end). Integrating that difference through the old mode's linear dynamics over sigma gives,
    with g the accelerations a unit mesh force causes (kick_dir) and D g their rate of change through
    the damping (kick_damp), to O(sigma^4) in velocity and O(sigma^5) in displacement:
        dv = kappa_c dact [(x'_c s^2/2 + f''_c s^3/6) g + x'_c s^3/6 D g],
        du = kappa_c dact [(x'_c s^3/6 + f''_c s^4/24) g + x'_c s^4/24 D g].
    The same formula holds for a switch made early (sigma < 0): then it is the correction that makes
    the new mode's trajectory from here meet the physical one at the crossing. sigma: from _refine_sigma.
    """
    dact = (1.0 if new != 0 else 0.0) - (1.0 if old != 0 else 0.0)
    xdc = xd - xdd * sigma  # at the crossing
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
        w[W_V, q] += cg * kick_dir[l, q] + cd * kick_damp[l, q]
        w[W_U, q] += cu * kick_dir[l, q] + cud * kick_damp[l, q]


@_inline
def _refine_sigma(x, xd, xdd, old, new, b, sigma, window):
    """The crossing's sigma from x - x' s + x'' s^2 / 2 = bound by Newton from the linear guess; nan
    where that is not a clean crossing within the window (grazing, or Newton leaving the window)."""
    bound = (new if old == 0 else old) * b
    for _ in range(3):
        f = x - bound - sigma * (xd - 0.5 * xdd * sigma)
        df = -xd + xdd * sigma
        if df == 0.0:
            return math.nan
        sigma -= f / df
    if not abs(sigma) <= window:
        return math.nan
    xdc = xd - xdd * sigma  # the velocity at the crossing: same direction, not much slower
    if not (xdc * xd > 0.0 and abs(xdc) >= 0.5 * abs(xd)):
        return math.nan
    return sigma


@_inline
def _region(x, b):
    if x > b:
        return 1
    if x < -b:
        return -1
    return 0




_crossing_outlined = _outlined(_crossing)


# ---------------------------------------------------------------- the located step


@_inline
def _reach(xd, xdd, h):
    """How far a mesh may move within a step h, a cheap bound: (|xd| + |xdd| h / 2) h."""
    return (abs(xd) + 0.5 * abs(xdd) * h) * h


@_inline
def _reach_mask(mx, mode, b, h, first):
    """Bit i set where mesh first + i (of the MASK_BITS from first) may reach its bound within a step h:
    _predicted_step's cheap bound, for all those meshes without a branch per mesh. Whether a mesh nears
    its bound is data the branch predictor cannot learn; the branch per mesh cost more than the test
    (bench_rk4_floor: 552 against 509 ns per step)."""
    near = 0
    for l in range(first, min(first + MASK_BITS, NM)):
        near |= int(_within(mx[X0, l], mode[l], b, _reach(mx[XD0, l], mx[XDD0, l], h))) << (l - first)
    return near


@_inline
def _window_mask(mx, mode, b, window, first):
    """Bit i set where mesh first + i ends a step within the switch window of its bound (_gap <= |xd|
    window), as _reach_mask."""
    near = 0
    for l in range(first, min(first + MASK_BITS, NM)):
        near |= int(_within(mx[X1, l], mode[l], b, abs(mx[XD1, l]) * window)) << (l - first)
    return near


@_inline
def _predicted_step(h, h_nom, b, window, mode, mx):
    """The step to take from here: h, or shorter where the quadratic Taylor prediction of a mesh leaves
    its contact mode first (a change within the window of the end is switched there instead)."""
    hs = h
    for first in range(0, NM, MASK_BITS):
        near = _reach_mask(mx, mode, b, h, first)
        while near:  # the meshes in the mask, in order
            l = first + trailing_zeros(near)
            near &= near - 1
            x0, xd0, xdd0 = mx[X0, l], mx[XD0, l], mx[XDD0, l]
            # the bound again for the step as cut so far (the mask's, for the whole step, holds for more)
            if _gap(x0, mode[l], b) <= _reach(xd0, xdd0, hs):
                hs = _predicted_exit(x0, xd0, xdd0, mode[l], b, hs)
    if h - hs <= window:
        hs = h
    return max(hs, 1e-9 * h_nom)


@_inline
def _changes_at_end(hs, state, model, config, work, pe):
    """After a trial step of hs: the contact changes to switch at its end (into cand, cand_sig, their
    count into flags[F_NCAND]), and the earliest change that must be located instead, as (fraction of
    the step, mesh), mesh -1 if none."""
    mode = state[8]
    _, _, _, b, window, _, _ = config
    ex, _, w, mx, _, cand, cand_sig, flags = work
    frac, which, n_cand = 1.0, -1, 0
    for first in range(0, NM, MASK_BITS):
        near = _window_mask(mx, mode, b, window, first)
        while near:
            l = first + trailing_zeros(near)
            near &= near - 1
            x1, xd1 = mx[X1, l], mx[XD1, l]
            nmode, sig = _exit(x1, xd1, mode[l], b, window)
            if nmode == 2:
                f, _ = _crossing_outlined(mx[X0, l], mx[XD0, l], x1, xd1, hs, mode[l], _region(x1, b), b, 0.0)
                if f < frac:
                    frac, which = f, l
            elif nmode != mode[l]:
                cand[0, n_cand], cand[1, n_cand], cand_sig[n_cand] = l, nmode, sig
                n_cand += 1
    if n_cand > 0:
        # mesh accelerations at the step's end from RK4's last stage (old modes): the kicks need them to
        # O(sigma) relative only (measured: no change in the error against an end-state evaluation)
        mesh_accel(w, W_K4, ex, pe, mx, XDD1)
        kept = 0
        for i in range(n_cand):
            l = cand[0, i]
            sig = _refine_sigma(mx[X1, l], mx[XD1, l], mx[XDD1, l], mode[l], cand[1, i], b, cand_sig[i], window)
            if sig == sig:  # noqa: PLR0124 - nan: not a clean crossing
                cand[0, kept], cand[1, kept], cand_sig[kept] = l, cand[1, i], sig
                kept += 1
            elif cand_sig[i] > 0.0:  # crossed, but not cleanly: locate it
                f, _ = _crossing_outlined(mx[X0, l], mx[XD0, l], mx[X1, l], mx[XD1, l], hs, mode[l],
                                          _region(mx[X1, l], b), b, 0.0)
                if f < frac:
                    frac, which = f, l
        n_cand = kept
    flags[F_NCAND] = n_cand
    return frac, which


@_inline
def _located_step(h, h_nom, splits, state, model, config, work, counters):
    """A step of at most h in frozen contact modes, cut short at the first change that must be located.
    Returns (step taken, splits so far, mesh that crosses at the very start or -1); the result is in
    w[W_NEW_U], w[W_NEW_V] and the end's mesh state in mx[X1], mx[XD1]."""
    phase, turns, mode, act, off = state[4], state[7], state[8], state[9], state[10]
    _, _, _, b, window, max_splits, _ = config
    ex, pre, w, mx, cs, _, _, flags = work
    ps = flags[F_START]
    pe = 2 - ps
    if not flags[F_PRE_OK]:
        fill_frozen(ex, ps, act, off, model[0], pre)
    flags[F_PRE_OK] = 0
    rhs_frozen(w, W_U, W_V, W_K1, pre, ps, model)
    if not flags[F_X0_OK]:
        mesh_state(w, W_U, W_V, ex, ps, mx, X0, mx, XD0)
    flags[F_X0_OK] = 0
    mesh_accel(w, W_K1, ex, ps, mx, XDD0)
    hs = _predicted_step(h, h_nom, b, window, mode, mx)
    while True:  # the step; redone shorter up to a contact change the prediction missed
        if flags[F_FAULTY]:
            _prepare(hs, h_nom, phase, turns, model, ex, cs, pe, True)
            fill_frozen(ex, MID, act, off, model[0], pre)
            fill_frozen(ex, pe, act, off, model[0], pre)
        else:
            _rotate(hs, h_nom, model[1], cs)
            _excite_frozen(cs, CM, SM, model[1], model[0], act, off, ex, pre, MID, False)
            _excite_frozen(cs, CE, SE, model[1], model[0], act, off, ex, pre, pe, True)
        rk4(hs, w, ex, pre, ps, pe, model, b, True, True)
        counters[C_TRIALS] += 1
        mesh_state(w, W_NEW_U, W_NEW_V, ex, pe, mx, X1, mx, XD1)
        flags[F_NCAND] = 0
        if splits >= max_splits:
            return hs, splits, -1
        frac, which = _changes_at_end(hs, state, model, config, work, pe)
        if which < 0:
            return hs, splits, -1
        splits += 1
        counters[C_CROSSINGS] += 1
        if frac * hs <= 1e-12 * (1.0 + hs):  # the crossing is at the start: switch in place
            return hs, splits, which
        hs = frac * hs


@_inline
def _set_mode(l, m, state, b):
    state[8][l] = m
    state[9][l] = 1.0 if m != 0 else 0.0
    state[10][l] = m * b


@_inline
def _accept_step(hs, locate, state, model, work):
    """The trial step becomes the state; the end's excitation, frozen-mode table and mesh state are the
    next step's start."""
    phase = state[4]
    omega = model[1]
    _, _, w, mx, cs, _, _, flags = work
    for q in range(NBOD):
        w[W_U, q] = w[W_NEW_U, q]
        w[W_V, q] = w[W_NEW_V, q]
    for n in range(NST):
        cs[C0, n] = cs[CE, n]
        cs[S0, n] = cs[SE, n]
        phase[n] += omega[n] * hs
    flags[F_START] = 2 - flags[F_START]
    flags[F_PRE_OK] = 1
    if locate:
        for l in range(NM):
            mx[X0, l] = mx[X1, l]
            mx[XD0, l] = mx[XD1, l]
        flags[F_X0_OK] = 1


@_inline
def _report_gap(hs, state, config, model):
    """Time from the end of a step of hs to the next report (sample or Poincare event): no switch is
    made early across it."""
    tau, sample_index, phase = state[0], state[1], state[4]
    dtau_sample = config[1]
    omega = model[1]
    t_end = tau[0] + hs
    next_sample = (sample_index[0] + 1) * dtau_sample
    if next_sample - t_end <= 1e-12 * (1.0 + t_end):
        next_sample += dtau_sample
    gap_ev = (TWO_PI - phase[0]) / omega[0]
    if gap_ev <= 1e-12:
        gap_ev += TWO_PI / omega[0]
    return min(next_sample - t_end, gap_ev)


@_inline
def _switch_at_end(hs, splits, state, model, config, work, counters, pending):
    """Contact changes at the end of an accepted step. Crossed up to a window ago: switch, the kick
    correcting the state for switching late. Due within the window: switch now, the kick correcting for
    switching early; until the crossing the state integrated is not the physical one, so a report here
    gives the state before these kicks, and no switch is made early across the next report (such a mesh
    is switched late instead, in a later step)."""
    mode = state[8]
    b, max_splits = config[3], config[5]
    kick_dir, kick_damp = model[6], model[7]
    ex, pre, w, mx, _, cand, cand_sig, flags = work
    ps = flags[F_START]
    if splits >= max_splits:  # the cuts ran out: take the modes the step ends in
        flags[F_NCAND] = 0
        flags[F_PRE_OK] = 0
        for l in range(NM):
            _set_mode(l, _region(mx[X1, l], b), state, b)
    n_cand = flags[F_NCAND]
    for i in range(n_cand):
        if cand_sig[i] >= 0.0:
            l = cand[0, i]
            _switch_kick(l, mode[l], cand[1, i], ex[ps, KAP, l], ex[ps, KD, l], mx[XD1, l], mx[XDD1, l],
                         cand_sig[i], kick_dir, kick_damp, w)
            counters[C_KICKS] += 1
    report_gap = _report_gap(hs, state, config, model) if n_cand > 0 else 0.0
    for i in range(n_cand):
        l = cand[0, i]
        if cand_sig[i] < 0.0 and -cand_sig[i] >= report_gap:
            cand[1, i] = mode[l]  # not now
        elif cand_sig[i] < 0.0:
            if not flags[F_EARLY]:
                flags[F_EARLY] = 1
                for q in range(NBOD):
                    w[W_EARLY_U, q] = w[W_U, q]
                    w[W_EARLY_V, q] = w[W_V, q]
            # kept until the next step: the stepper takes these back when a parameter changes between
            # calls (the kick assumed the old dynamics up to the crossing)
            pending[1 + pending[0]] = l
            pending[1 + NM + pending[0]] = mode[l]
            pending[0] += 1
            _switch_kick(l, mode[l], cand[1, i], ex[ps, KAP, l], ex[ps, KD, l], mx[XD1, l], mx[XDD1, l],
                         cand_sig[i], kick_dir, kick_damp, w)
            counters[C_KICKS] += 1
    if n_cand > 0:
        flags[F_X0_OK] = 0
    for i in range(n_cand):
        l = cand[0, i]
        _set_mode(l, cand[1, i], state, b)
        fill_frozen_mesh(ex, ps, l, state[9], state[10], model[0], pre)  # the rest of pre[ps] still holds


# ---------------------------------------------------------------- samples and events


_prepare_outlined = _outlined(_prepare)
_rk4_outlined = _outlined(rk4)


@_inline
def _integrate_to(target, h_nom, state, model, config, work, counters, pending):
    """Integrate from tau[0] to exactly target (the next nominal step boundary or Poincare event)."""
    tau, phase, turns = state[0], state[4], state[7]
    method, b = config[2], config[3]
    ex, pre, w, _, cs, _, _, flags = work
    splits = 0
    while True:
        h = target - tau[0]
        if h <= 1e-13 * (1.0 + abs(target)):
            break
        if abs(h - h_nom) <= 1e-12 * h_nom:  # the nominal step, up to round-off in target
            h = h_nom
        flags[F_EARLY] = 0
        pending[0] = 0
        if method == METHOD_PLAIN:
            hs = h
            ps = flags[F_START]
            _prepare_outlined(h, h_nom, phase, turns, model, ex, cs, 2 - ps, flags[F_FAULTY])
            _rk4_outlined(h, w, ex, pre, ps, 2 - ps, model, b, False, False)
            counters[C_TRIALS] += 1
        else:
            hs, splits, graze = _located_step(h, h_nom, splits, state, model, config, work, counters)
            if graze >= 0:
                counters[C_GRAZES] += 1
                m = state[8][graze]
                _set_mode(graze, 0 if m != 0 else _region(work[3][X1, graze], b), state, b)
                continue
        counters[C_STEPS] += 1
        _accept_step(hs, method == METHOD_LOCATE, state, model, work)
        if method == METHOD_LOCATE:
            _switch_at_end(hs, splits, state, model, config, work, counters, pending)
        if hs == h:
            break
        tau[0] += hs
    tau[0] = target


@_jit
def _poincare_event(state, model, work, out):
    """At a stage-1 phase of exactly 2 pi k: record the event; False if the event buffer is full."""
    tau, phase, turns = state[0], state[4], state[7]
    ex, _, w, _, cs, _, _, flags = work
    ev_tau, ev_x, ev_xd = out[6], out[7], out[8]
    flags[F_PRE_OK] = 0
    flags[F_X0_OK] = 0
    phase[0] = 0.0  # exactly 2 pi k: the section does not drift
    turns[0] += 1
    cs[C0, 0] = 1.0
    cs[S0, 0] = 0.0
    ps = flags[F_START]
    excitation_at_phase(cs, phase, turns, model, ex, ps, flags[F_FAULTY])
    n_ev = flags[F_NEV]
    if n_ev >= ev_tau.shape[0]:
        return False
    ev_tau[n_ev] = tau[0]
    ru = W_EARLY_U if flags[F_EARLY] else W_U
    mesh_state(w, ru, ru + 1, ex, ps, ev_x, n_ev, ev_xd, n_ev)
    flags[F_NEV] = n_ev + 1
    return True


@_jit
def _resynchronise(state, model, work):
    """Recompute the rotated cos/sin from the integrated phases, and the start's excitation from them."""
    phase, turns = state[4], state[7]
    ex, _, _, _, cs, _, _, flags = work
    flags[F_PRE_OK] = 0
    flags[F_X0_OK] = 0
    for n in range(NST):
        cs[C0, n] = math.cos(phase[n])
        cs[S0, n] = math.sin(phase[n])
    excitation_at_phase(cs, phase, turns, model, ex, flags[F_START], flags[F_FAULTY])


@_inline
def _integrate_sample(state, model, config, work, out, counters, pending):
    """Integrate one sample interval, its nominal steps and the Poincare events in it; False if the
    event buffer overflowed."""
    tau, sample_index, phase, turns = state[0], state[1], state[4], state[7]
    sub_steps, dtau_sample = config[0], config[1]
    omega = model[1]
    h_nom = dtau_sample / sub_steps
    base = sample_index[0] * dtau_sample
    ok = True
    j = 0
    while j < sub_steps:
        target = mul_add(float(j + 1), h_nom, base) if j + 1 < sub_steps else (sample_index[0] + 1) * dtau_sample
        t_ev = tau[0] + (TWO_PI - phase[0]) / omega[0]
        is_event = t_ev <= target
        if is_event:
            target = t_ev
        _integrate_to(target, h_nom, state, model, config, work, counters, pending)
        if is_event:
            ok = _poincare_event(state, model, work, out) and ok
        else:
            j += 1
    sample_index[0] += 1
    tau[0] = sample_index[0] * dtau_sample
    for n in range(NST):
        if phase[n] >= TWO_PI:
            whole = math.floor(phase[n] / TWO_PI)
            phase[n] -= TWO_PI * whole
            turns[n] += int(whole)
    if sample_index[0] & (RESYNC_SAMPLES - 1) == 0:  # by sample index: call splits do not matter
        _resynchronise(state, model, work)
    return ok


@_inline
def _write_sample(k, state, config, work, out):
    """Sample k of out from the state (the state before any early kick); False if it diverged."""
    tau, phase, turns = state[0], state[4], state[7]
    divergence_limit = config[6]
    ex, _, w, _, cs, _, _, flags = work
    out_tau, out_x, out_xd, out_phase, out_cs, out_turns = out[0], out[1], out[2], out[3], out[4], out[5]
    out_tau[k] = tau[0]
    for n in range(NST):  # mesh phase = 2 pi turns + phase: which tooth is in mesh, where the carrier is
        out_phase[k, n] = phase[n]
        out_cs[0, k, n] = cs[C0, n]  # cos and sin of the phase, as the excitation used them
        out_cs[1, k, n] = cs[S0, n]
        out_turns[k, n] = turns[n]
    ru = W_EARLY_U if flags[F_EARLY] else W_U
    mesh_state(w, ru, ru + 1, ex, flags[F_START], out_x, k, out_xd, k)
    for l in range(NC):
        if not (abs(out_x[k, l]) <= divergence_limit and abs(out_xd[k, l]) <= divergence_limit):
            return False
    return True


@_inline
def _begin_call(state, model, config, work):
    """Load the state into the call's rows and set the per-call flags."""
    phase, turns, u, v, c, s = state[4], state[7], state[2], state[3], state[5], state[6]
    sub_steps, dtau_sample = config[0], config[1]
    omega, fault = model[1], model[5]
    ex, _, w, _, cs, _, _, flags = work
    h_nom = dtau_sample / sub_steps
    for q in range(NBOD):
        w[W_U, q] = u[q]
        w[W_V, q] = v[q]
    for n in range(NST):
        cs[C0, n] = c[n]
        cs[S0, n] = s[n]
        cs[ROT_C, n] = math.cos(0.5 * omega[n] * h_nom)
        cs[ROT_S, n] = math.sin(0.5 * omega[n] * h_nom)
    flags[F_FAULTY] = 0
    for l in range(NM):
        if fault[l, F_PERIOD] != 0.0:
            flags[F_FAULTY] = 1
    flags[F_PRE_OK] = 0
    flags[F_X0_OK] = 0
    flags[F_EARLY] = 0
    flags[F_NCAND] = 0
    flags[F_NEV] = 0
    if flags[F_EX_VALID] == 0:  # otherwise ex[start] is the last call's end: the same as one call throughout
        excitation_at_phase(cs, phase, turns, model, ex, flags[F_START], flags[F_FAULTY])
        flags[F_EX_VALID] = 1


@_jit
def advance(n_samples, state, model, config, work, out, counters, pending):
    """Integrate n_samples output samples; returns (samples done, Poincare events, status). See the
    module docstring for the argument groups and what a call changes."""
    u, v, c, s = state[2], state[3], state[5], state[6]
    w, cs, flags = work[2], work[4], work[7]
    _begin_call(state, model, config, work)
    done, status = n_samples, STATUS_OK
    for k in range(n_samples):
        if not _integrate_sample(state, model, config, work, out, counters, pending):
            status = STATUS_EVENT_OVERFLOW
        if not _write_sample(k, state, config, work, out):
            done, status = k + 1, STATUS_DIVERGED
            break
    for q in range(NBOD):
        u[q] = w[W_U, q]
        v[q] = w[W_V, q]
    for n in range(NST):
        c[n] = cs[C0, n]
        s[n] = cs[S0, n]
    return done, flags[F_NEV], status


def empty_work() -> tuple:
    """Scratch arrays for advance (the work group), allocated once per stepper."""
    return (np.zeros((3, 5, NM)), np.zeros((3, 2, NM)), np.zeros((W_ROWS, NBOD)), np.zeros((6, NC)),
            np.zeros((8, NST)), np.zeros((2, NM), dtype=np.int64), np.zeros(NM), np.zeros(NUM_FLAGS, dtype=np.int64))


@_jit_alloc
def frozen_accel(u, v, kappa, act, off, model):
    """Body accelerations of the frozen-mode right-hand side at u, v with stiffness factors kappa, contact
    factors act and offsets off per mesh, no excitation (the stepper builds its kick tables and stability
    limit from it, so they follow the kernel's conventions by construction)."""
    ex = np.zeros((3, 5, NM))
    pre = np.zeros((3, 2, NM))
    w = np.zeros((W_ROWS, NBOD))
    for l in range(NM):
        ex[START, KAP, l] = kappa[l]
    fill_frozen(ex, START, act, off, model[0], pre)
    w[W_U, :] = u
    w[W_V, :] = v
    rhs_frozen(w, W_U, W_V, W_K1, pre, START, model)
    return w[W_K1].copy()


@_jit_alloc
def mesh_state_at(u, v, cs, phase, turns, model):
    """xbar and dxbar/dtau of every coordinate at body state u, v and the phases (cos cs[C0], sin cs[S0]),
    tooth faults included."""
    ex = np.zeros((3, 5, NM))
    excitation_at_phase(cs, phase, turns, model, ex, START, True)
    w = np.zeros((W_ROWS, NBOD))
    w[W_U, :] = u
    w[W_V, :] = v
    x = np.zeros((1, NC))
    xd = np.zeros((1, NC))
    mesh_state(w, W_U, W_V, ex, START, x, 0, xd, 0)
    return x[0], xd[0]
