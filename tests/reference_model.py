"""Independent reference implementation of the multistage planetary gear model.

A slow, plain test oracle for the fast solver. It follows /work/shared/MODEL.md
(section numbers in the comments refer to that file) and reads the same ROS 2
parameter YAML (values under ``sim_node`` -> ``ros__parameters``).

It integrates the body coordinates u (11 for the paper's two stages), made
dimensionless as ubar = u / b_c with tau = w_d t as time, removes the rigid mode
by M-orthogonal projection of the acceleration (section 2), and reports the
mesh coordinates xbar = A ubar - ebar(tau) and their tau-derivatives.

Only numpy, scipy and pyyaml; no ROS, no numba. Written for clarity; the right-hand
side forms its constant matrices once, since the suite calls it millions of times.

Usage as a script:
    /tmp/venv/bin/python tests/reference_model.py [path/to/preset.yaml]
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
import scipy.linalg
import yaml
from scipy.integrate import solve_ivp

# --------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------

def load_params(path) -> dict:
    """Read a ROS 2 parameter YAML and return the sim_node/ros__parameters dict."""
    with open(path, "r") as fh:
        doc = yaml.safe_load(fh)
    return dict(doc["sim_node"]["ros__parameters"])


# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------

class Reference:
    """Reference model built from a parameter dict (see ``build``).

    Public attributes (all plain numpy / python values):
      n_stages, planets           stages and planets per stage
      body_names                  body order: per stage sun, planets, carrier
      channel_names               mesh coordinate order (paper's Eq. 9)
      M                           equivalent masses M_j = I_j / r_bj^2, kg (section 1)
      A                           connectivity, rows = coordinates, cols = bodies (section 2)
      rank_A                      numerical rank of A
      v                           rigid-mode null vector of A (unit 2-norm, v[s1] > 0)
      m_eq1, w_d, b_c             dimensionless scaling (section 5)
      k_m, k_a, c                 per coordinate mean stiffness, fluctuation, damping
                                  (c at the YAML's xi)
      T                           external force vector on bodies, N (section 4)
      torque_out                  the T_out actually used, N m
      stage_ratio                 w_m(n)/w_m(n+1) per joint (section 3)
      Omega                       dimensionless mesh frequency per stage (YAML omega_m)
      phi_k, phi_e                per coordinate stiffness / error phases, rad
      ubar0, ubar0_dot            initial body state (section 6), YAML values
      x0, x0_dot                  the actual xbar(0), xbar'(0) this gives
    """

    def __init__(self, params: dict):
        p = params
        self.params = dict(p)
        N = [int(n) for n in p["planets"]]
        S = len(N)
        self.n_stages = S
        self.planets = N

        def stage_list(key):
            vals = [float(x) for x in p[key]]
            if len(vals) != S:
                raise ValueError(f"{key}: expected {S} entries, got {len(vals)}")
            return vals

        def joint_list(key):
            vals = [float(x) for x in p[key]]
            if len(vals) != S - 1:
                raise ValueError(f"{key}: expected {S - 1} entries, got {len(vals)}")
            return vals

        Zs = stage_list("sun_teeth")
        Zr = stage_list("ring_teeth")
        Is = stage_list("sun_inertia")
        Ip = stage_list("planet_inertia")
        Ir = stage_list("ring_inertia")
        Ic = stage_list("carrier_inertia")
        rs = stage_list("sun_base_radius")
        rp = stage_list("planet_base_radius")
        rr = stage_list("ring_base_radius")
        rc = stage_list("carrier_radius")
        ksp = stage_list("k_sp")
        krp = stage_list("k_rp")
        kasp = stage_list("k_a_sp")
        karp = stage_list("k_a_rp")
        gamma_sr = stage_list("gamma_sr")
        K_shaft = joint_list("shaft_stiffness") if S > 1 else []
        c_shaft = joint_list("shaft_damping") if S > 1 else []
        ka_ratio = float(p.get("k_a_ratio", 0.0))
        self.b_c = float(p["nominal_clearance"])
        self.E = float(p["error_amplitude"])              # Ebar = E / b_c
        self.xi = float(p["xi"])
        self.omega_m = float(p["omega_m"])
        self.backlash = float(p["backlash"])              # bbar = b / b_c

        # ---- section 1: bodies and equivalent masses M_j = I_j / r_bj^2 ----
        body_names, M = [], []
        sun_idx, planet_idx, carrier_idx = [], [], []
        for n in range(S):
            sun_idx.append(len(M))
            body_names.append(f"s{n + 1}")
            M.append(Is[n] / rs[n] ** 2)
            pl = []
            for i in range(N[n]):
                pl.append(len(M))
                body_names.append(f"p{n + 1}_{i + 1}")
                M.append(Ip[n] / rp[n] ** 2)
            planet_idx.append(pl)
            carrier_idx.append(len(M))
            body_names.append(f"c{n + 1}")
            M.append(Ic[n] / rc[n] ** 2)             # carrier: I_ce / r_bc^2
        self.M = np.array(M)
        self.body_names = body_names
        self.sun_idx, self.planet_idx, self.carrier_idx = sun_idx, planet_idx, carrier_idx
        nb = len(M)
        self.n_bodies = nb

        # ---- section 2: mesh coordinates (paper Eq. 9 order) and A ----
        # x_sp = u_s - u_p - u_c - e_sp ; x_rp = u_p - u_c - e_rp ; x_cs = u_c(n) - u_s(n+1)
        rows, names = [], []
        stage_of, is_mesh = [], []          # stage index per coordinate; mesh (True) or shaft
        k_m, k_a, c_at = [], [], []         # per coordinate; c_at = c / xi for meshes
        shaft_c = []                        # shaft damping (not scaled by xi)
        phi_e, phi_k = [], []
        soff = float(p.get("stiffness_phase_offset", 0.0))
        phasing = str(p.get("planet_phasing", "sequential"))
        if phasing not in ("sequential", "in_phase"):
            raise ValueError(f"planet_phasing: unknown value {phasing!r}")
        for n in range(S):
            Ms, Mp, Mr = Is[n] / rs[n] ** 2, Ip[n] / rp[n] ** 2, Ir[n] / rr[n] ** 2
            # section 4: corrected mesh damping, c = 2 xi sqrt(k_m / (1/M_a + 1/M_b))
            csp_per_xi = 2.0 * math.sqrt(ksp[n] / (1.0 / Ms + 1.0 / Mp))
            crp_per_xi = 2.0 * math.sqrt(krp[n] / (1.0 / Mr + 1.0 / Mp))
            ka_s = ka_ratio * ksp[n] if ka_ratio > 0 else kasp[n]
            ka_r = ka_ratio * krp[n] if ka_ratio > 0 else karp[n]
            # section 3: planet angles psi_i and mesh phases
            psi = [2.0 * math.pi * i / N[n] if phasing == "sequential" else 0.0
                   for i in range(N[n])]
            for i in range(N[n]):                      # sun-planet meshes
                r = np.zeros(nb)
                r[sun_idx[n]] += 1.0
                r[planet_idx[n][i]] -= 1.0
                r[carrier_idx[n]] -= 1.0
                rows.append(r)
                names.append(f"x_s{n + 1}p{i + 1}")
                stage_of.append(n); is_mesh.append(True)
                k_m.append(ksp[n]); k_a.append(ka_s); c_at.append(csp_per_xi); shaft_c.append(0.0)
                pe = -Zs[n] * psi[i]
                phi_e.append(pe); phi_k.append(pe + soff)
            for i in range(N[n]):                      # ring-planet meshes (ring fixed)
                r = np.zeros(nb)
                r[planet_idx[n][i]] += 1.0
                r[carrier_idx[n]] -= 1.0
                rows.append(r)
                names.append(f"x_r{n + 1}p{i + 1}")
                stage_of.append(n); is_mesh.append(True)
                k_m.append(krp[n]); k_a.append(ka_r); c_at.append(crp_per_xi); shaft_c.append(0.0)
                pe = Zr[n] * psi[i] + gamma_sr[n]
                phi_e.append(pe); phi_k.append(pe + soff)
        for n in range(S - 1):                         # shafts carrier n -> sun n+1
            r = np.zeros(nb)
            r[carrier_idx[n]] += 1.0
            r[sun_idx[n + 1]] -= 1.0
            rows.append(r)
            names.append(f"x_c{n + 1}s{n + 2}")
            stage_of.append(-1); is_mesh.append(False)
            k_m.append(K_shaft[n]); k_a.append(0.0); c_at.append(0.0); shaft_c.append(c_shaft[n])
            phi_e.append(0.0); phi_k.append(0.0)
        self.A = np.array(rows)
        self.channel_names = names
        self.n_coords = len(names)
        self.stage_of = np.array(stage_of, dtype=int)
        self.is_mesh = np.array(is_mesh, dtype=bool)
        self.k_m = np.array(k_m)
        self.k_a = np.array(k_a)
        self._c_per_xi = np.array(c_at)
        self._c_shaft = np.array(shaft_c)
        self.c = self._damping(self.xi)
        self.phi_e = np.array(phi_e)
        self.phi_k = np.array(phi_k)
        self.rank_A = int(np.linalg.matrix_rank(self.A))

        # ---- section 2: rigid mode = null vector of A (found numerically) ----
        ns = scipy.linalg.null_space(self.A)
        if ns.shape[1] != 1:
            raise ValueError(f"A has a {ns.shape[1]}-dimensional null space; expected 1")
        v = ns[:, 0]
        if v[sun_idx[0]] < 0:
            v = -v
        self.v = v
        self._vMv = float(v @ (self.M * v))

        # ---- section 5: dimensionless scaling ----
        Ms1, Mp1, Mc1 = self.M[sun_idx[0]], self.M[planet_idx[0][0]], self.M[carrier_idx[0]]
        self.m_eq1 = 1.0 / (1.0 / Ms1 + 1.0 / Mp1 + 1.0 / Mc1)
        self.w_d = math.sqrt(ksp[0] / self.m_eq1)

        # ---- section 3: stage frequency ratios w_m(n)/w_m(n+1) ----
        mode = str(p.get("frequency_ratio_mode", "given"))
        if mode == "given":
            self.stage_ratio = joint_list("frequency_ratio") if S > 1 else []
        elif mode == "geometric":
            # w_m(n) = w_c(n) Z_r(n); sun n+1 turns with carrier n;
            # w_m(n+1) = w_s(n+1) Z_s Z_r / (Z_s + Z_r) of stage n+1.
            self.stage_ratio = [Zr[n] * (Zs[n + 1] + Zr[n + 1]) / (Zs[n + 1] * Zr[n + 1])
                                for n in range(S - 1)]
        else:
            raise ValueError(f"frequency_ratio_mode: unknown value {mode!r}")
        self.Omega = self._stage_omegas(self.omega_m)

        # ---- section 4: external loads ----
        T_in = float(p.get("torque_in", 0.0))
        r_bs1, r_bc_last = rs[0], rc[-1]
        if bool(p.get("balance_load", True)):
            # net rigid-mode force v^T T = 0:
            #   v_s1 T_in / r_bs1 - v_c T_out / r_bc = 0
            T_out = T_in * (r_bc_last / r_bs1) * v[sun_idx[0]] / v[carrier_idx[-1]]
        else:
            T_out = float(p.get("torque_out", 0.0))
        self.torque_in = T_in
        self.torque_out = T_out
        T = np.zeros(nb)
        T[sun_idx[0]] += T_in / r_bs1
        T[carrier_idx[-1]] -= T_out / r_bc_last
        self.T = T

        # ---- section 6: initial state at the YAML's values ----
        self.initial_x = np.array([float(x) for x in p["initial_x"]])
        self.initial_xdot = np.array([float(x) for x in p["initial_xdot"]])
        if self.initial_x.shape != (self.n_coords,) or self.initial_xdot.shape != (self.n_coords,):
            raise ValueError(f"initial_x / initial_xdot must have {self.n_coords} entries")
        self.ubar0, self.ubar0_dot, self.x0, self.x0_dot = self.initial_state()

    # ---------------------------------------------------------------- helpers

    def _damping(self, xi):
        """Per-coordinate viscous coefficient, N s/m (section 4)."""
        return xi * self._c_per_xi + self._c_shaft

    def _stage_omegas(self, omega_m):
        """Omega_1 = omega_m, Omega_{n+1} = Omega_n / ratio_n (section 3)."""
        om = [float(omega_m)]
        for r in self.stage_ratio:
            om.append(om[-1] / r)
        return np.array(om)

    def _coord_omega(self, omega_m):
        """Dimensionless mesh frequency of each coordinate (0 for shafts)."""
        om = self._stage_omegas(omega_m)
        w = np.zeros(self.n_coords)
        w[self.is_mesh] = om[self.stage_of[self.is_mesh]]
        return w

    def excitation(self, tau, omega_m=None):
        """ebar(tau), ebar'(tau) and k(tau) (N/m) per coordinate (section 3).

        Phase phi_n(tau) = Omega_n tau (constant frequency in the reference).
        The shaft rows have no error and constant stiffness.
        """
        om = self._coord_omega(self.omega_m if omega_m is None else omega_m)
        ph = om * tau
        e = np.where(self.is_mesh, self.E * np.sin(ph + self.phi_e), 0.0)
        e_dot = np.where(self.is_mesh, self.E * om * np.cos(ph + self.phi_e), 0.0)
        k = self.k_m + self.k_a * np.cos(ph + self.phi_k)
        return e, e_dot, k

    def _project(self, a):
        """Remove the rigid-mode component M-orthogonally (section 2)."""
        return a - self.v * (self.v @ (self.M * a)) / self._vMv

    def initial_state(self, omega_m=None, x0=None, x0_dot=None):
        """Section 6: least-squares consistent initial body state.

        ubar(0) = pinv(A)(x0 + ebar(0)), ubar'(0) = pinv(A)(x0' + ebar'(0)),
        rigid component removed from both. Returns (ubar0, ubar0_dot, x0, x0_dot)
        with the *actual* mesh state this gives.
        """
        x0 = self.initial_x if x0 is None else np.asarray(x0, float)
        x0_dot = self.initial_xdot if x0_dot is None else np.asarray(x0_dot, float)
        e0, e0_dot, _ = self.excitation(0.0, omega_m)
        Ap = np.linalg.pinv(self.A)
        u0 = self._project(Ap @ (x0 + e0))
        u0_dot = self._project(Ap @ (x0_dot + e0_dot))
        return u0, u0_dot, self.A @ u0 - e0, self.A @ u0_dot - e0_dot

    # ---------------------------------------------------------------- dynamics

    def _make_rhs(self, xi, omega_m, backlash):
        """Right-hand side in dimensionless body coordinates (sections 3-5).

        State y = [ubar, ubar'], ubar = u / b_c, ' = d/dtau, tau = w_d t.
        Dimensional: M u_tt = T - A^T f, f_l = k_l g(x_l) + c_l x_l,t.
        With x = b_c xbar, x_t = w_d b_c xbar', g(x) = b_c gbar(xbar):
            f = b_c (k gbar(xbar) + c w_d xbar')
            ubar'' = P (1 / (w_d^2 b_c)) M^-1 (T - A^T f)
        with P the M-orthogonal projection that removes the rigid mode (section 2).
        The linear maps that do not change with the state are formed once here, so a
        call does only what depends on tau and y (scipy calls it about 7500 times per
        mesh period at rtol 1e-10).
        """
        A, M, nb, nc = self.A, self.M, self.n_bodies, self.n_coords
        b_c, w_d = self.b_c, self.w_d
        bbar = float(backlash)
        scale = 1.0 / (w_d * w_d * b_c)
        # meshes come first, shafts after them (the channel order of section 2)
        nm = int(self.is_mesh.sum())
        assert self.is_mesh[:nm].all() and not self.is_mesh[nm:].any()
        # section 2: P a = a - v (v . M a) / (v . M v)
        P = np.eye(nb) - np.outer(self.v, self.v * M) / self._vMv
        a_load = P @ (scale * self.T / M)                 # section 4: constant external torques
        G = P @ ((scale * b_c) * (A.T / M[:, None]))      # mesh and shaft forces fbar -> ubar''
        cw = self._damping(xi) * w_d                      # section 4: viscous term, always on
        AA = np.zeros((2 * nc, 2 * nb))                   # [A u, A u'] from y in one product
        AA[:nc, :nb] = A
        AA[nc:, nb:] = A
        # section 3 with phase Omega_n tau: one sine gives, per mesh, ebar = E sin(ph + phi_e),
        # ebar' = E Omega cos(ph + phi_e), and per coordinate k - k_m = k_a cos(ph + phi_k)
        om = self._coord_omega(omega_m)
        W = np.concatenate([om[:nm], om[:nm], om])
        Phi = np.concatenate([self.phi_e[:nm], self.phi_e[:nm] + 0.5 * math.pi, self.phi_k + 0.5 * math.pi])
        Amp = np.concatenate([np.full(nm, self.E), self.E * om[:nm], self.k_a])
        k_m = self.k_m
        # section 3, Eq. 7: gbar(x) = x - clip(x, -bbar, bbar) on meshes; a zero-width clip keeps
        # the shafts linear
        lo = np.where(self.is_mesh, -bbar, 0.0)
        hi = np.where(self.is_mesh, bbar, 0.0)

        def rhs(tau, y):
            X = AA @ y
            q = Amp * np.sin(W * tau + Phi)
            X[:nm] -= q[:nm]                  # x = A u - e (section 2)
            X[nc:nc + nm] -= q[nm:2 * nm]     # x' = A u' - e'
            x = X[:nc]
            g = x - np.minimum(np.maximum(x, lo), hi)
            a = a_load - G @ ((k_m + q[2 * nm:]) * g + cw * X[nc:])
            return np.concatenate([y[nb:], a])

        return rhs

    def solve(self, tau_eval, rtol=1e-10, atol=1e-12, xi=None, omega_m=None, backlash=None):
        """Integrate from tau = 0 and return (xbar, xbar') at tau_eval.

        Both arrays have shape (len(tau_eval), n_coords), in channel order.
        xi, omega_m, backlash override the YAML values for this solve (the
        initial state is rebuilt with the overridden omega_m, since ebar'(0)
        depends on it).
        """
        xi = self.xi if xi is None else float(xi)
        omega_m = self.omega_m if omega_m is None else float(omega_m)
        backlash = self.backlash if backlash is None else float(backlash)
        tau_eval = np.atleast_1d(np.asarray(tau_eval, dtype=float))
        u0, u0_dot, _, _ = self.initial_state(omega_m)
        y0 = np.concatenate([u0, u0_dot])
        rhs = self._make_rhs(xi, omega_m, backlash)
        t_end = float(tau_eval.max()) if tau_eval.size else 0.0
        sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", t_eval=tau_eval,
                        dense_output=False, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        x = np.empty((tau_eval.size, self.n_coords))
        xd = np.empty_like(x)
        for j, tau in enumerate(sol.t):
            x[j], xd[j] = self._mesh_coordinates(sol.y[:, j], tau, omega_m)
        self.last_nfev = sol.nfev
        return x, xd

    def _mesh_coordinates(self, y, tau, omega_m):
        """(xbar, xbar') from the body state y = [ubar, ubar'] at tau (section 2: x = A u - e)."""
        nb = self.n_bodies
        e, e_dot, _ = self.excitation(tau, omega_m)
        return self.A @ y[:nb] - e, self.A @ y[nb:] - e_dot

    def solve_piecewise(self, segments, tau_eval, rtol=1e-11, atol=1e-13):
        """(xbar, xbar') at tau_eval for an operating point that changes at given instants.

        segments: [(tau_start, xi, omega_m, backlash), ...], the first starting at 0. The state and the
        stage-1 mesh phase are continuous at each change (the phase is integrated, section 3); within a
        segment the phase runs at that segment's Omega, so the constant-frequency right-hand side is used
        with its time shifted to continue the phase.
        """
        tau_eval = np.asarray(tau_eval, dtype=float)
        om0 = segments[0][2]
        u0, u0_dot, _, _ = self.initial_state(om0)
        y = np.concatenate([u0, u0_dot])
        x = np.empty((tau_eval.size, self.n_coords))
        xd = np.empty_like(x)
        ends = [s[0] for s in segments[1:]] + [float(tau_eval.max())]
        phase = 0.0  # stage-1 mesh phase at the segment's start
        for (t0, xi, om, b), t1 in zip(segments, ends):
            shift = phase / om - t0  # the segment's reference time: phase = om (tau + shift)
            sol = solve_ivp(self._make_rhs(xi, om, b), (t0 + shift, t1 + shift), y, method="DOP853",
                            dense_output=True, rtol=rtol, atol=atol)
            if not sol.success:
                raise RuntimeError(f"solve_ivp failed: {sol.message}")
            inside = np.flatnonzero((tau_eval > t0) & (tau_eval <= t1)) if t0 > 0 else np.flatnonzero(tau_eval <= t1)
            for j in inside:
                x[j], xd[j] = self._mesh_coordinates(sol.sol(tau_eval[j] + shift), tau_eval[j] + shift, om)
            y = sol.sol(t1 + shift)
            phase = om * (t1 + shift)
        return x, xd

    def poincare(self, n_periods, rtol=1e-10, atol=1e-12, xi=None, omega_m=None, backlash=None):
        """(xbar, xbar') at tau_k = 2 pi k / Omega_1, k = 1..n_periods (section 7)."""
        om = self.omega_m if omega_m is None else float(omega_m)
        tau = 2.0 * math.pi * np.arange(1, int(n_periods) + 1) / om
        return self.solve(tau, rtol=rtol, atol=atol, xi=xi, omega_m=om, backlash=backlash)


def build(params: dict) -> Reference:
    """Build the reference model from a parameter dict (``load_params``)."""
    return Reference(params)


# --------------------------------------------------------------------------

if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "..", "config", "paper.yaml")
    ref = build(load_params(path))
    np.set_printoptions(precision=6, suppress=False, linewidth=110)
    print(f"preset           : {os.path.normpath(path)}")
    print(f"bodies           : {' '.join(ref.body_names)}")
    print(f"channels         : {' '.join(ref.channel_names)}")
    print(f"w_d              : {ref.w_d:.3f} rad/s ({ref.w_d / (2 * math.pi):.1f} Hz)")
    print(f"m_eq1            : {ref.m_eq1:.6f} kg")
    print(f"rank A           : {ref.rank_A}  (A is {ref.A.shape[0]} x {ref.A.shape[1]})")
    print(f"null vector / v_c_last: {ref.v / ref.v[ref.carrier_idx[-1]] * 0.5}")
    print(f"stage ratios     : {ref.stage_ratio}, Omega per stage: {ref.Omega}")
    print(f"T_in, T_out      : {ref.torque_in}, {ref.torque_out}")
    print("x(0) obtained    :")
    for name, a, b in zip(ref.channel_names, ref.x0, ref.x0_dot):
        print(f"   {name:8s} x = {a:+.6f}   x' = {b:+.3e}")
    n_per = 200
    t0 = time.perf_counter()
    x, xd = ref.poincare(n_per, xi=0.1, omega_m=1.06)
    dt = time.perf_counter() - t0
    j = ref.channel_names.index("x_r1p1")
    print(f"200-period solve (xi=0.1, omega_m=1.06, DOP853 rtol=1e-10 atol=1e-12): "
          f"{dt:.2f} s wall, {ref.last_nfev} RHS evaluations")
    print(f"   last 5 Poincare x_r1p1: {x[-5:, j]}")
    print(f"   last 5 Poincare x_r1p1': {xd[-5:, j]}")
