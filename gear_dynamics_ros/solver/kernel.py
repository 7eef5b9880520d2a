"""Compiled right-hand side and RK4 stepper (numba, allocation-free).

The kernel knows the one structure the package models: planetary stages in
series, each with a sun, N planets and a carrier (ring fixed), carrier n driving
sun n+1 through a shaft. Bodies of stage n are stored as [sun, planets, carrier]
from ``body_offset[n]``; its mesh coordinates as [sun-planet 1..N, ring-planet
1..N] from ``mesh_offset[n]``; shafts follow all meshes. Any number of stages
and planets is supported; exploiting the structure (no index tables in the hot
loop) is what makes it fast.

State: dimensionless body displacements ``u`` and velocities ``v`` (d/dtau),
stage mesh phases with their cosines and sines, and the contact mode of every
mesh (-1: negative flank in contact, 0: inside the clearance, +1: positive
flank in contact).

With METHOD_LOCATE, the right-hand side uses the frozen mode of each mesh (a
smooth function); a trial step is checked for contact changes, and a step that
contains one is cut at the first crossing, found by safeguarded Newton on the
cubic Hermite interpolant of the mesh displacement, and the mode switched there.
This keeps RK4's fourth order across the backlash kinks. With METHOD_PLAIN,
g(x) is evaluated at every stage, as plain fixed-step RK4 does (second order at
the kinks; kept to show the difference).

Excitation table ``ex[point, quantity, mesh]`` holds, at the start, middle and
end of the current step, ebar, debar/dtau and kappa = k(t)/k_m,sp1 of every mesh.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TWO_PI = 2.0 * math.pi
START, MID, END = 0, 1, 2
E, ED, KAP = 0, 1, 2

# mesh table columns: kappa_m, Re/Im of kappa_a e^{i phi_k}, Re/Im of Ebar e^{i phi_e}, zeta
KM, KRE, KIM, PRE, PIM, ZETA = range(6)

# fault table columns: tooth period (0: no fault on this mesh), residue of the faulty tooth, stiffness
# reduction at the pulse peak, extra transmission error at the pulse peak, the mesh's own phase offset
F_PERIOD, F_RESIDUE, F_STIFFNESS, F_ERROR, F_PHASE = range(5)

# counter slots
C_STEPS, C_TRIALS, C_CROSSINGS, C_GRAZES = range(4)
STATUS_OK, STATUS_DIVERGED, STATUS_EVENT_OVERFLOW = 0, 1, 2
# contact handling: plain RK4 on g(x); frozen modes with steps cut at located crossings
METHOD_PLAIN, METHOD_LOCATE = 0, 1

# fused multiply-add and reciprocal flags only: they keep NaN and inf semantics,
# which the divergence guard relies on
_jit = nb.njit(cache=True, nogil=True, fastmath={"contract", "arcp"})
# inner functions are inlined at the numba IR level: calls with many array
# arguments otherwise cost reference counting on every evaluation
_inline = nb.njit(cache=True, nogil=True, inline="always", fastmath={"contract", "arcp"})


@_inline
def excitation(c, s, omega, mesh_stage, mesh, ex, point):
    """Fill ex[point] from stage phase cosines c and sines s."""
    for l in range(mesh.shape[0]):
        n = mesh_stage[l]
        cn, sn = c[n], s[n]
        ex[point, E, l] = mesh[l, PRE] * sn + mesh[l, PIM] * cn
        ex[point, ED, l] = omega[n] * (mesh[l, PRE] * cn - mesh[l, PIM] * sn)
        ex[point, KAP, l] = mesh[l, KM] + mesh[l, KRE] * cn - mesh[l, KIM] * sn


@_inline
def apply_faults(ex, point, dt, phase, turns, omega, mesh_stage, fault):
    """Local tooth faults on top of ex[point]: while the faulty tooth is in a mesh, that mesh's stiffness
    drops and its transmission error grows by a sin^2 pulse over the tooth's mesh cycle.

    The mesh cycle count of mesh l is floor(turns + (phase + omega dt + phi_l) / 2 pi); the faulty tooth
    is in mesh when that count is congruent to the residue modulo the tooth period. The pulse is zero,
    with zero slope, at both ends of the cycle, so the excitation stays smooth.
    """
    for l in range(fault.shape[0]):
        period = fault[l, F_PERIOD]
        if period == 0.0:
            continue
        n = mesh_stage[l]
        total = turns[n] + (phase[n] + omega[n] * dt + fault[l, F_PHASE]) / TWO_PI
        k = math.floor(total)
        if (k - fault[l, F_RESIDUE]) % period != 0.0:
            continue
        frac = total - k
        sn = math.sin(math.pi * frac)
        pulse = sn * sn
        ex[point, KAP, l] *= 1.0 - fault[l, F_STIFFNESS] * pulse
        ex[point, E, l] += fault[l, F_ERROR] * pulse
        ex[point, ED, l] += fault[l, F_ERROR] * 0.5 * omega[n] * math.sin(TWO_PI * frac)


@_inline
def backlash_g(x, b):
    if x > b:
        return x - b
    if x < -b:
        return x + b
    return 0.0


@_inline
def rhs(u, v, ex, point, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, acc, row):
    """Accelerations d2ubar/dtau2 into acc[row] (the rigid mode is already out of acc0)."""
    nst = body_offset.shape[0]
    for n in range(nst):
        sb = body_offset[n]
        npl = planets[n]
        cb = sb + npl + 1
        m0 = mesh_offset[n]
        us, uc, vs, vc = u[sb], u[cb], v[sb], v[cb]
        fsum_s = 0.0
        fsum_c = 0.0
        for i in range(npl):
            p = sb + 1 + i
            ls = m0 + i
            lr = m0 + npl + i
            up, vp = u[p], v[p]
            xs = us - up - uc - ex[point, E, ls]
            ws = vs - vp - vc - ex[point, ED, ls]
            xr = up - uc - ex[point, E, lr]
            wr = vp - vc - ex[point, ED, lr]
            if locate:
                fs = act[ls] * ex[point, KAP, ls] * (xs - off[ls]) + mesh[ls, ZETA] * ws
                fr = act[lr] * ex[point, KAP, lr] * (xr - off[lr]) + mesh[lr, ZETA] * wr
            else:
                fs = ex[point, KAP, ls] * backlash_g(xs, b) + mesh[ls, ZETA] * ws
                fr = ex[point, KAP, lr] * backlash_g(xr, b) + mesh[lr, ZETA] * wr
            fsum_s += fs
            fsum_c += fs + fr
            acc[row, p] = acc0[p] + minv[p] * (fs - fr)
        acc[row, sb] = acc0[sb] - minv[sb] * fsum_s
        acc[row, cb] = acc0[cb] + minv[cb] * fsum_c
    for j in range(nst - 1):
        cb = body_offset[j] + planets[j] + 1
        sb = body_offset[j + 1]
        f = shaft[j, 0] * (u[cb] - u[sb]) + shaft[j, 1] * (v[cb] - v[sb])
        acc[row, cb] -= minv[cb] * f
        acc[row, sb] += minv[sb] * f


@_inline
def mesh_state(u, v, ex, point, body_offset, planets, mesh_offset, x, xd):
    """xbar = A ubar - ebar and its tau-derivative, all coordinates."""
    nst = body_offset.shape[0]
    for n in range(nst):
        sb = body_offset[n]
        npl = planets[n]
        cb = sb + npl + 1
        m0 = mesh_offset[n]
        for i in range(npl):
            p = sb + 1 + i
            ls, lr = m0 + i, m0 + npl + i
            x[ls] = u[sb] - u[p] - u[cb] - ex[point, E, ls]
            xd[ls] = v[sb] - v[p] - v[cb] - ex[point, ED, ls]
            x[lr] = u[p] - u[cb] - ex[point, E, lr]
            xd[lr] = v[p] - v[cb] - ex[point, ED, lr]
    nm = mesh_offset[nst - 1] + 2 * planets[nst - 1]
    for j in range(nst - 1):
        cb = body_offset[j] + planets[j] + 1
        sb = body_offset[j + 1]
        x[nm + j] = u[cb] - u[sb]
        xd[nm + j] = v[cb] - v[sb]


@_inline
def rk4(h, u, v, ex, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, w):
    """One RK4 step; ex must hold START, MID, END. Result in w[8] (u), w[9] (v)."""
    # rows of w: 0-3 stage accelerations, 4 trial u, 5 trial v, 6-7 stage velocities, 8-9 result
    n = u.shape[0]
    hh = 0.5 * h
    rhs(u, v, ex, START, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, w, 0)
    for j in range(n):
        w[4, j] = u[j] + hh * v[j]
        w[6, j] = v[j] + hh * w[0, j]
    rhs(w[4], w[6], ex, MID, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, w, 1)
    for j in range(n):
        w[4, j] = u[j] + hh * w[6, j]
        w[7, j] = v[j] + hh * w[1, j]
    rhs(w[4], w[7], ex, MID, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, w, 2)
    for j in range(n):
        w[4, j] = u[j] + h * w[7, j]
        w[5, j] = v[j] + h * w[2, j]
    rhs(w[4], w[5], ex, END, act, off, mesh, locate, b, minv, acc0, body_offset, planets, mesh_offset, shaft, w, 3)
    h6 = h / 6.0
    for j in range(n):
        w[8, j] = u[j] + h6 * (v[j] + 2.0 * w[6, j] + 2.0 * w[7, j] + w[5, j])
        w[9, j] = v[j] + h6 * (w[0, j] + 2.0 * w[1, j] + 2.0 * w[2, j] + w[3, j])


@_inline
def _hermite(x0, d0, x1, d1, h, t):
    t2 = t * t
    t3 = t2 * t
    return (2 * t3 - 3 * t2 + 1) * x0 + (t3 - 2 * t2 + t) * h * d0 + (-2 * t3 + 3 * t2) * x1 + (t3 - t2) * h * d1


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
def _region(x, b):
    if x > b:
        return 1
    if x < -b:
        return -1
    return 0


@_inline
def _prepare(h, h_nom, rot, c, s, omega, mesh_stage, mesh, ex, cm, sm, ce, se, phase, turns, fault, faulty):
    """Phase cos/sin at the middle and end of a step of size h, and ex there.

    rot[0], rot[1] hold cos, sin of omega h_nom / 2 (the nominal step's rotation).
    """
    for n in range(c.shape[0]):
        if h == h_nom:
            rc = rot[0, n]
            rs = rot[1, n]
        else:
            rc = math.cos(0.5 * omega[n] * h)
            rs = math.sin(0.5 * omega[n] * h)
        cm[n] = c[n] * rc - s[n] * rs
        sm[n] = s[n] * rc + c[n] * rs
        ce[n] = cm[n] * rc - sm[n] * rs
        se[n] = sm[n] * rc + cm[n] * rs
    excitation(cm, sm, omega, mesh_stage, mesh, ex, MID)
    excitation(ce, se, omega, mesh_stage, mesh, ex, END)
    if faulty:
        apply_faults(ex, MID, 0.5 * h, phase, turns, omega, mesh_stage, fault)
        apply_faults(ex, END, h, phase, turns, omega, mesh_stage, fault)


@_jit
def advance(n_samples, sub_steps, dtau_sample, sample_index, st, u, v, phase, c, s, mode, act, off, method, b,
            mesh, mesh_stage, omega, minv, acc0, body_offset, planets, mesh_offset, shaft,
            ex, w, wx, cm, sm, ce, se,
            counters, max_splits, out_tau, out_x, out_xd, ev_tau, ev_x, ev_xd, divergence_limit,
            turns, out_phase, out_turns, fault):
    """Advance by n_samples output samples; returns (samples done, events, status).

    Sample k of the run lies at tau = k * dtau_sample exactly (sample_index[0]
    is k of the last sample written). Poincare events, where the stage-1 phase
    reaches 2 pi k, are stepped to exactly; the phase is then set to 0 exactly.
    ``turns`` counts the whole mesh cycles of each stage; each sample reports
    the stage phases and turns.
    Each sample interval is crossed in sub_steps nominal steps; a step is cut at
    a Poincare event and at every located contact change. (One function, not
    several: numba calls with dozens of array arguments cost reference counting.)
    """
    nst = phase.shape[0]
    nm = mesh.shape[0]
    nbod = u.shape[0]
    x0, xd0, x1, xd1 = wx[0], wx[1], wx[2], wx[3]
    faulty = False
    for l in range(fault.shape[0]):
        if fault[l, F_PERIOD] != 0.0:
            faulty = True
    n_ev = 0
    status = STATUS_OK
    h_nom = dtau_sample / sub_steps
    rot = np.empty((2, nst))
    for n in range(nst):
        rot[0, n] = math.cos(0.5 * omega[n] * h_nom)
        rot[1, n] = math.sin(0.5 * omega[n] * h_nom)
    excitation(c, s, omega, mesh_stage, mesh, ex, START)
    if faulty:
        apply_faults(ex, START, 0.0, phase, turns, omega, mesh_stage, fault)
    for k in range(n_samples):
        base = sample_index[0] * dtau_sample
        j = 0
        while j < sub_steps:
            target = base + (j + 1) * h_nom if j + 1 < sub_steps else (sample_index[0] + 1) * dtau_sample
            is_event = False
            t_ev = st[0] + (TWO_PI - phase[0]) / omega[0]
            if t_ev <= target:
                target = t_ev
                is_event = True
            # ---- integrate from st[0] to exactly target
            splits = 0
            while True:
                h = target - st[0]
                if h <= 1e-13 * (1.0 + abs(target)):
                    break
                if abs(h - h_nom) <= 1e-12 * h_nom:  # the nominal step, up to round-off in target
                    h = h_nom
                _prepare(h, h_nom, rot, c, s, omega, mesh_stage, mesh, ex, cm, sm, ce, se, phase, turns, fault, faulty)
                rk4(h, u, v, ex, act, off, mesh, method != METHOD_PLAIN, b, minv, acc0, body_offset, planets, mesh_offset,
                    shaft, w)
                counters[C_TRIALS] += 1
                which = -1
                if method == METHOD_LOCATE:
                    frac = 1.0
                    nxt_mode = 0
                    mesh_state(w[8], w[9], ex, END, body_offset, planets, mesh_offset, x1, xd1)
                    have_start = False
                    for l in range(nm):
                        r = _region(x1[l], b)
                        if r != mode[l]:
                            if splits >= max_splits:  # give up cutting: take the mode the step ends in
                                mode[l] = r
                                act[l] = 1.0 if r != 0 else 0.0
                                off[l] = r * b
                                continue
                            if not have_start:
                                mesh_state(u, v, ex, START, body_offset, planets, mesh_offset, x0, xd0)
                                have_start = True
                            f, nmode = _crossing(x0[l], xd0[l], x1[l], xd1[l], h, mode[l], r, b, 0.0)
                            if f < frac:
                                frac, which, nxt_mode = f, l, nmode
                    if which >= 0:
                        splits += 1
                        counters[C_CROSSINGS] += 1
                        hc = frac * h
                        if hc > 1e-12 * (1.0 + h):
                            _prepare(hc, h_nom, rot, c, s, omega, mesh_stage, mesh, ex, cm, sm, ce, se, phase, turns, fault,
                                     faulty)
                            rk4(hc, u, v, ex, act, off, mesh, True, b, minv, acc0, body_offset, planets,
                                mesh_offset, shaft, w)
                            counters[C_TRIALS] += 1
                            h = hc
                        else:  # grazing: the crossing is at the start of the step; switch in place
                            counters[C_GRAZES] += 1
                            h = 0.0
                        mode[which] = nxt_mode
                        act[which] = 1.0 if nxt_mode != 0 else 0.0
                        off[which] = nxt_mode * b
                if h > 0.0:
                    counters[C_STEPS] += 1
                    for q in range(nbod):
                        u[q] = w[8, q]
                        v[q] = w[9, q]
                    for n in range(nst):
                        c[n] = ce[n]
                        s[n] = se[n]
                        phase[n] += omega[n] * h
                    for q in range(3):
                        for l in range(nm):
                            ex[START, q, l] = ex[END, q, l]
                if which < 0:
                    break
                st[0] += h
            st[0] = target
            # ----
            if is_event:
                phase[0] = 0.0  # exactly 2 pi k
                turns[0] += 1
                c[0] = 1.0
                s[0] = 0.0
                excitation(c, s, omega, mesh_stage, mesh, ex, START)
                if faulty:
                    apply_faults(ex, START, 0.0, phase, turns, omega, mesh_stage, fault)
                if n_ev < ev_tau.shape[0]:
                    ev_tau[n_ev] = st[0]
                    mesh_state(u, v, ex, START, body_offset, planets, mesh_offset, ev_x[n_ev], ev_xd[n_ev])
                    n_ev += 1
                else:
                    status = STATUS_EVENT_OVERFLOW
            else:
                j += 1
        sample_index[0] += 1
        st[0] = sample_index[0] * dtau_sample
        # resynchronise the rotated cos/sin with the integrated phases
        for n in range(nst):
            if phase[n] >= TWO_PI:
                whole = math.floor(phase[n] / TWO_PI)
                phase[n] -= TWO_PI * whole
                turns[n] += int(whole)
            c[n] = math.cos(phase[n])
            s[n] = math.sin(phase[n])
        excitation(c, s, omega, mesh_stage, mesh, ex, START)
        if faulty:
            apply_faults(ex, START, 0.0, phase, turns, omega, mesh_stage, fault)
        out_tau[k] = st[0]
        for n in range(nst):  # mesh phase = 2 pi turns + phase: which tooth is in mesh, where the carrier is
            out_phase[k, n] = phase[n]
            out_turns[k, n] = turns[n]
        mesh_state(u, v, ex, START, body_offset, planets, mesh_offset, out_x[k], out_xd[k])
        for l in range(out_x.shape[1]):
            if not (abs(out_x[k, l]) <= divergence_limit and abs(out_xd[k, l]) <= divergence_limit):
                return k + 1, n_ev, STATUS_DIVERGED
    return n_samples, n_ev, status


def empty_work(num_bodies: int, num_coords: int, num_meshes: int, num_stages: int) -> dict[str, np.ndarray]:
    """Scratch arrays for the kernel, allocated once per stepper."""
    return {
        "ex": np.zeros((3, 3, num_meshes)),
        "w": np.zeros((10, num_bodies)),
        "wx": np.zeros((4, num_coords)),
        "cm": np.zeros(num_stages),
        "sm": np.zeros(num_stages),
        "ce": np.zeros(num_stages),
        "se": np.zeros(num_stages),
    }
