/* A C transcription of gear_dynamics_ros.solver.kernel.advance, for bench/bench_numba_vs_c.py only.

The package does not use it. It exists to answer one question with a measurement: how much of the
kernel's time is numba's code generation, and how much the arithmetic of the located RK4 scheme itself.
It follows kernel.py statement by statement (same helpers, same order of operations, same data layout),
so gcc sees exactly the work numba sees, with restrict pointers (which numba cannot express) and,
with -DSPEC, the train's structure as compile-time constants (bench writes structure.h).
The benchmark checks it against the numba kernel (identical step, crossing and kick counts; samples
equal to round-off) before timing anything. Change it together with kernel.py.
*/
#include <math.h>
#include <stdint.h>
#include <string.h>
#define R restrict
#define TWO_PI 6.283185307179586
enum {START=0, MID=1, END=2};
enum {E=0, ED=1, KAP=2, EDD=3, KD=4};
enum {KM=0, KRE=1, KIM=2, PRE=3, PIM=4, ZETA=5};
enum {F_PERIOD=0, F_RESIDUE=1, F_STIFFNESS=2, F_ERROR=3, F_PHASE=4};
enum {PK=0, PZ=1, PC=2};
enum {C_STEPS=0, C_TRIALS=1, C_CROSSINGS=2, C_GRAZES=3, C_KICKS=4};
#define RESYNC 64

#ifdef SPEC
#include "structure.h"  /* NST, NM, NB, NC and the tables BO, PL, MO, MS of one train */
#else
#define NST (t->nst)
#define NM (t->nm)
#define NB (t->nb)
#define BO t->bo
#define PL t->pl
#define MO t->mo
#define MS t->ms
#endif
typedef struct {
    int nst, nm, nb, nc;
    const int64_t *bo, *pl, *mo, *ms;
    const double *mesh, *omega, *minv, *acc0, *shaft, *fault, *kick_dir, *kick_damp;
    double b;
} T;

#define EX(p,q,l) ex[((p)*5+(q))*nm+(l)]
#define PREA(p,q,l) pre[((p)*3+(q))*nm+(l)]

static inline void excitation(const T *t, const double *R c, const double *R s, double *R ex, int point, int derivs) {
    int nm = NM; const double *mesh = t->mesh;
    for (int l = 0; l < nm; l++) {
        int n = MS[l];
        double cn = c[n], sn = s[n], wn = t->omega[n];
        double pre_ = mesh[6*l+PRE], pim = mesh[6*l+PIM], kre = mesh[6*l+KRE], kim = mesh[6*l+KIM];
        double e = pre_*sn + pim*cn;
        EX(point,E,l) = e;
        EX(point,ED,l) = wn*(pre_*cn - pim*sn);
        EX(point,KAP,l) = mesh[6*l+KM] + kre*cn - kim*sn;
        if (derivs) { EX(point,EDD,l) = -wn*wn*e; EX(point,KD,l) = -wn*(kre*sn + kim*cn); }
    }
}

static void apply_faults(const T *t, double *R ex, int point, double dt, const double *R phase, const int64_t *R turns) {
    int nm = NM; const double *fault = t->fault;
    for (int l = 0; l < nm; l++) {
        double period = fault[5*l+F_PERIOD];
        if (period == 0.0) continue;
        int n = MS[l];
        double total = turns[n] + (phase[n] + t->omega[n]*dt + fault[5*l+F_PHASE]) / TWO_PI;
        double k = floor(total);
        double r = fmod(k - fault[5*l+F_RESIDUE], period); if (r != 0.0 && (r < 0) != (period < 0)) r += period;
        if (r != 0.0) continue;
        double frac = total - k, sn = sin(M_PI*frac), pulse = sn*sn, om = t->omega[n];
        EX(point,KD,l) = EX(point,KD,l)*(1.0 - fault[5*l+F_STIFFNESS]*pulse) - EX(point,KAP,l)*fault[5*l+F_STIFFNESS]*0.5*om*sin(TWO_PI*frac);
        EX(point,KAP,l) *= 1.0 - fault[5*l+F_STIFFNESS]*pulse;
        EX(point,E,l) += fault[5*l+F_ERROR]*pulse;
        EX(point,ED,l) += fault[5*l+F_ERROR]*0.5*om*sin(TWO_PI*frac);
        EX(point,EDD,l) += fault[5*l+F_ERROR]*0.5*om*om*cos(TWO_PI*frac);
    }
}

static inline double backlash_g(double x, double b) { return x > b ? x - b : (x < -b ? x + b : 0.0); }

static inline void shaft_coupling(const T *t, const double *R u, const double *R v, double *R acc) {
    for (int j = 0; j < NST - 1; j++) {
        int cb = BO[j] + PL[j] + 1, sb = BO[j+1];
        double f = t->shaft[2*j]*(u[cb]-u[sb]) + t->shaft[2*j+1]*(v[cb]-v[sb]);
        acc[cb] -= t->minv[cb]*f; acc[sb] += t->minv[sb]*f;
    }
}

static inline void rhs(const T *t, const double *R u, const double *R v, const double *R ex, int point, double *R acc) {
    int nm = NM; double b = t->b;
    for (int n = 0; n < NST; n++) {
        int sb = BO[n], npl = PL[n], cb = sb + npl + 1, m0 = MO[n];
        double us = u[sb], uc = u[cb], vs = v[sb], vc = v[cb], fss = 0.0, fsc = 0.0;
        for (int i = 0; i < npl; i++) {
            int p = sb + 1 + i, ls = m0 + i, lr = m0 + npl + i;
            double up = u[p], vp = v[p];
            double xs = us - up - uc - EX(point,E,ls), ws = vs - vp - vc - EX(point,ED,ls);
            double xr = up - uc - EX(point,E,lr), wr = vp - vc - EX(point,ED,lr);
            double fs = EX(point,KAP,ls)*backlash_g(xs,b) + t->mesh[6*ls+ZETA]*ws;
            double fr = EX(point,KAP,lr)*backlash_g(xr,b) + t->mesh[6*lr+ZETA]*wr;
            fss += fs; fsc += fs + fr;
            acc[p] = t->acc0[p] + t->minv[p]*(fs - fr);
        }
        acc[sb] = t->acc0[sb] - t->minv[sb]*fss;
        acc[cb] = t->acc0[cb] + t->minv[cb]*fsc;
    }
    shaft_coupling(t, u, v, acc);
}

static inline void fill_frozen_mesh(const T *t, const double *R ex, int point, int l, const double *R act, const double *R off, double *R pre) {
    int nm = NM;
    double k = act[l]*EX(point,KAP,l), z = t->mesh[6*l+ZETA];
    PREA(point,PK,l) = k; PREA(point,PZ,l) = z;
    PREA(point,PC,l) = k*(EX(point,E,l) + off[l]) + z*EX(point,ED,l);
}
static inline void fill_frozen(const T *t, const double *R ex, int point, const double *R act, const double *R off, double *R pre) {
    for (int l = 0; l < NM; l++) fill_frozen_mesh(t, ex, point, l, act, off, pre);
}

static inline void rhs_frozen(const T *t, const double *R u, const double *R v, const double *R pre, int point, double *R acc) {
    int nm = NM;
    for (int n = 0; n < NST; n++) {
        int sb = BO[n], npl = PL[n], cb = sb + npl + 1, m0 = MO[n];
        double us = u[sb], uc = u[cb], vs = v[sb], vc = v[cb], fss = 0.0, fsc = 0.0;
        for (int i = 0; i < npl; i++) {
            int p = sb + 1 + i, ls = m0 + i, lr = m0 + npl + i;
            double up = u[p], vp = v[p];
            double fs = PREA(point,PK,ls)*(us - up - uc) + PREA(point,PZ,ls)*(vs - vp - vc) - PREA(point,PC,ls);
            double fr = PREA(point,PK,lr)*(up - uc) + PREA(point,PZ,lr)*(vp - vc) - PREA(point,PC,lr);
            fss += fs; fsc += fs + fr;
            acc[p] = t->acc0[p] + t->minv[p]*(fs - fr);
        }
        acc[sb] = t->acc0[sb] - t->minv[sb]*fss;
        acc[cb] = t->acc0[cb] + t->minv[cb]*fsc;
    }
    shaft_coupling(t, u, v, acc);
}

static inline void mesh_state(const T *t, const double *R u, const double *R v, const double *R ex, int point, double *R x, double *R xd) {
    int nm = NM;
    for (int n = 0; n < NST; n++) {
        int sb = BO[n], npl = PL[n], cb = sb + npl + 1, m0 = MO[n];
        double us = u[sb], uc = u[cb], vs = v[sb], vc = v[cb];
        for (int i = 0; i < npl; i++) {
            int p = sb + 1 + i, ls = m0 + i, lr = m0 + npl + i;
            double up = u[p], vp = v[p];
            x[ls] = us - up - uc - EX(point,E,ls);
            xd[ls] = vs - vp - vc - EX(point,ED,ls);
            x[lr] = up - uc - EX(point,E,lr);
            xd[lr] = vp - vc - EX(point,ED,lr);
        }
    }
    int nmm = MO[NST-1] + 2*PL[NST-1];
    for (int j = 0; j < NST - 1; j++) {
        int cb = BO[j] + PL[j] + 1, sb = BO[j+1];
        x[nmm+j] = u[cb] - u[sb]; xd[nmm+j] = v[cb] - v[sb];
    }
}

static inline void rhs_any(const T *t, const double *R u, const double *R v, const double *R ex, int point, int locate, const double *R pre, double *R acc) {
    if (locate) rhs_frozen(t, u, v, pre, point, acc); else rhs(t, u, v, ex, point, acc);
}

/* w rows: 0-3 stage accelerations, 4 trial u, 5 trial v, 6-7 stage velocities, 8-9 result */
static inline void rk4(const T *t, double h, const double *R u, const double *R v, const double *R ex, int locate,
                       double *R w, const double *R pre, int have_k1, int ps, int pe) {
    int nb = NB; double hh = 0.5*h;
    double *w0 = w, *w1 = w+nb, *w2 = w+2*nb, *w3 = w+3*nb, *w4 = w+4*nb, *w5 = w+5*nb, *w6 = w+6*nb, *w7 = w+7*nb, *w8 = w+8*nb, *w9 = w+9*nb;
    if (!have_k1) rhs_any(t, u, v, ex, ps, locate, pre, w0);
    for (int j = 0; j < nb; j++) { w4[j] = u[j] + hh*v[j]; w6[j] = v[j] + hh*w0[j]; }
    rhs_any(t, w4, w6, ex, MID, locate, pre, w1);
    for (int j = 0; j < nb; j++) { w4[j] = u[j] + hh*w6[j]; w7[j] = v[j] + hh*w1[j]; }
    rhs_any(t, w4, w7, ex, MID, locate, pre, w2);
    for (int j = 0; j < nb; j++) { w4[j] = u[j] + h*w7[j]; w5[j] = v[j] + h*w2[j]; }
    rhs_any(t, w4, w5, ex, pe, locate, pre, w3);
    double h6 = h/6.0;
    for (int j = 0; j < nb; j++) {
        w8[j] = u[j] + h6*(v[j] + 2.0*w6[j] + 2.0*w7[j] + w5[j]);
        w9[j] = v[j] + h6*(w0[j] + 2.0*w1[j] + 2.0*w2[j] + w3[j]);
    }
}

static double crossing(double x0, double d0, double x1, double d1, double h, int m_old, int m_new, double b, double lo) {
    double bound, direction;
    if (m_old == 0) { bound = m_new > 0 ? b : -b; direction = m_new > 0 ? -1.0 : 1.0; }
    else { bound = m_old*b; direction = (double)m_old; }
    double a0 = direction*(x0 - bound), a1 = direction*h*d0;
    double a2 = direction*(3.0*(x1 - x0) - h*(2.0*d0 + d1));
    double a3 = direction*(2.0*(x0 - x1) + h*(d0 + d1));
    double hi = 1.0;
    double f_lo = a0 + lo*(a1 + lo*(a2 + lo*a3));
    double f_hi = a0 + a1 + a2 + a3;
    f_lo = 0.0 > f_lo ? 0.0 : f_lo;
    double tt = (f_lo - f_hi > 0.0) ? lo + (hi - lo)*f_lo/(f_lo - f_hi) : hi;
    for (int it = 0; it < 30; it++) {
        double f = a0 + tt*(a1 + tt*(a2 + tt*a3));
        if (f >= 0.0) lo = tt; else hi = tt;
        if (hi - lo <= 1e-12) break;
        double df = a1 + tt*(2.0*a2 + 3.0*tt*a3);
        double t_new = df != 0.0 ? tt - f/df : 0.5*(lo + hi);
        if (!(lo < t_new && t_new < hi)) t_new = 0.5*(lo + hi);
        if (fabs(t_new - tt) <= 1e-13) { double r = t_new > lo ? t_new : lo; return r < hi ? r : hi; }
        tt = t_new;
    }
    return hi;
}

static inline void mesh_accel(const T *t, const double *R a, const double *R ex, int point, double *R xdd) {
    int nm = NM;
    for (int n = 0; n < NST; n++) {
        int sb = BO[n], npl = PL[n], cb = sb + npl + 1, m0 = MO[n];
        for (int i = 0; i < npl; i++) {
            int p = sb + 1 + i, ls = m0 + i, lr = m0 + npl + i;
            xdd[ls] = a[sb] - a[p] - a[cb] - EX(point,EDD,ls);
            xdd[lr] = a[p] - a[cb] - EX(point,EDD,lr);
        }
    }
}

static inline double first_root(double f0, double f1, double f2, double t_max) {
    if (f0 + t_max*(f1 + t_max*f2) >= 0.0 && !(f2 > 0.0 && -f1 < 2.0*f2*t_max && f1 < 0.0)) return t_max;
    if (f2 == 0.0) return f1 < 0.0 ? -f0/f1 : t_max;
    double disc = f1*f1 - 4.0*f2*f0;
    if (disc < 0.0) return t_max;
    double sq = sqrt(disc);
    double qq = f1 < 0.0 ? -0.5*(f1 - sq) : -0.5*(f1 + sq);
    double r1 = qq/f2, r2 = qq != 0.0 ? f0/qq : t_max, tt = t_max;
    if (0.0 < r1 && r1 < tt) tt = r1;
    if (0.0 < r2 && r2 < tt) tt = r2;
    return tt;
}
static inline double pmax0(double a) { return 0.0 > a ? 0.0 : a; }  /* python max(a, 0.0) */
static inline double predicted_exit(double x, double xd, double xdd, int m, double b, double t_max) {
    if (m == 0) {
        double tt = first_root(pmax0(b - x), -xd, -0.5*xdd, t_max);
        return first_root(pmax0(x + b), xd, 0.5*xdd, tt);
    }
    double d = (double)m;
    return first_root(pmax0(d*(x - m*b)), d*xd, 0.5*d*xdd, t_max);
}
static inline double gap(double x, int m, double b) { return m == 0 ? b - fabs(x) : m*x - b; }

static inline int exit_(double x, double xd, int m, double b, double window, double *sig) {
    *sig = 0.0;
    if (m == 0) {
        if (x > b) {
            if (xd > 0.0) { if (x - b <= xd*window) { *sig = (x - b)/xd; return 1; } return 2; }
            return (x - b <= -xd*window) ? 0 : 2;
        }
        if (x < -b) {
            if (xd < 0.0) { if (-b - x <= -xd*window) { *sig = (x + b)/xd; return -1; } return 2; }
            return (-b - x <= xd*window) ? 0 : 2;
        }
        if (xd > 0.0 && b - x <= xd*window) { *sig = (x - b)/xd; return 1; }
        if (xd < 0.0 && x + b <= -xd*window) { *sig = (x + b)/xd; return -1; }
        return 0;
    }
    double d = (double)m, g = d*x - b, rate = d*xd;
    if (g < 0.0) {
        if (rate < 0.0) { if (-g <= -rate*window && g >= -2.0*b) { *sig = g/rate; return 0; } return 2; }
        return (-g <= rate*window) ? m : 2;
    }
    if (rate < 0.0 && g <= -rate*window) { *sig = g/rate; return 0; }
    return m;
}

static inline void switch_kick(const T *t, int l, int old, int nw, double kappa, double dkappa, double xd, double xdd, double sigma, double *R u, double *R v) {
    double dact = (nw != 0 ? 1.0 : 0.0) - (old != 0 ? 1.0 : 0.0);
    double xdc = xd - xdd*sigma, kc = kappa - dkappa*sigma;
    double fdd = xdd + 2.0*xdc*dkappa/kc;
    double s2 = sigma*sigma, s3 = s2*sigma, c = kc*dact;
    double cg = c*(xdc*s2*0.5 + fdd*s3/6.0), cd = c*xdc*s3/6.0;
    double cu = c*(xdc*s3/6.0 + fdd*s2*s2/24.0), cud = c*xdc*s2*s2/24.0;
    const double *kd = t->kick_dir + (int64_t)l*NB, *kp = t->kick_damp + (int64_t)l*NB;
    for (int q = 0; q < NB; q++) { v[q] += cg*kd[q] + cd*kp[q]; u[q] += cu*kd[q] + cud*kp[q]; }
}

static inline double refine_sigma(double x, double xd, double xdd, int old, int nw, double b, double sigma, double window) {
    double bound = (old == 0 ? nw : old)*b;
    for (int i = 0; i < 3; i++) {
        double f = x - bound - sigma*(xd - 0.5*xdd*sigma), df = -xd + xdd*sigma;
        if (df == 0.0) return NAN;
        sigma -= f/df;
    }
    if (!(fabs(sigma) <= window)) return NAN;
    double xdc = xd - xdd*sigma;
    if (!(xdc*xd > 0.0 && fabs(xdc) >= 0.5*fabs(xd))) return NAN;
    return sigma;
}
static inline int region(double x, double b) { return x > b ? 1 : (x < -b ? -1 : 0); }

static inline void prepare(const T *t, double h, double h_nom, const double *R rot, const double *R c, const double *R s,
    double *R ex, double *R cm, double *R sm, double *R ce, double *R se, const double *R phase, const int64_t *R turns, int faulty, int pe) {
    int nst = NST;
    for (int n = 0; n < nst; n++) {
        double rc, rs;
        if (h == h_nom) { rc = rot[n]; rs = rot[nst+n]; }
        else { rc = cos(0.5*t->omega[n]*h); rs = sin(0.5*t->omega[n]*h); }
        cm[n] = c[n]*rc - s[n]*rs; sm[n] = s[n]*rc + c[n]*rs;
        ce[n] = cm[n]*rc - sm[n]*rs; se[n] = sm[n]*rc + cm[n]*rs;
    }
    excitation(t, cm, sm, ex, MID, 0);
    excitation(t, ce, se, ex, pe, 1);
    if (faulty) { apply_faults(t, ex, MID, 0.5*h, phase, turns); apply_faults(t, ex, pe, h, phase, turns); }
}

static void excitation_at_phase(const T *t, const double *c, const double *s, double *ex, int point, const double *phase, const int64_t *turns, int faulty) {
    excitation(t, c, s, ex, point, 1);
    if (faulty) apply_faults(t, ex, point, 0.0, phase, turns);
}

/* kernel.advance: returns the samples done (-1: train too large for this transcription);
   ret[0] = Poincare events, ret[1] = status */
int64_t advance_c(int64_t n_samples, int64_t sub_steps, double dtau_sample, int64_t *R sample_index, double *R st,
    double *R u, double *R v, double *R phase, double *R c, double *R s, int64_t *R mode, double *R act, double *R off,
    int64_t method, double b, const double *mesh, const int64_t *ms, const double *omega, const double *minv, const double *acc0,
    const int64_t *bo, const int64_t *pl, const int64_t *mo, const double *shaft, int64_t nst, int64_t nm, int64_t nbod, int64_t nc,
    double *R ex, double *R w, double *R wx, double *R cm, double *R sm, double *R ce, double *R se, double *R pre,
    int64_t *R counters, int64_t max_splits, double *R out_tau, double *R out_x, double *R out_xd,
    double *R ev_tau, double *R ev_x, double *R ev_xd, int64_t ev_cap, double divergence_limit,
    int64_t *R turns, double *R out_phase, int64_t *R out_turns, const double *fault, double window,
    const double *kick_dir, const double *kick_damp, int64_t *R ex_valid, double *R out_cs, int64_t *R pending,
    int64_t *R ret)
{
    T tt = {(int)nst, (int)nm, (int)nbod, (int)nc, bo, pl, mo, ms, mesh, omega, minv, acc0, shaft, fault, kick_dir, kick_damp, b};
    const T *t = &tt;
#ifdef SPEC
    nst = NST; nm = NM; nbod = NB; nc = NC;
#endif
    double *x0 = wx, *xd0 = wx+nc, *x1 = wx+2*nc, *xd1 = wx+3*nc, *xdd0 = wx+4*nc, *xdd1 = wx+5*nc;
    double *w0 = w, *w3 = w+3*nbod, *w8 = w+8*nbod, *w9 = w+9*nbod;
    int faulty = 0;
    for (int l = 0; l < nm; l++) if (fault[5*l+F_PERIOD] != 0.0) faulty = 1;
    int64_t n_ev = 0; int status = 0;
    double h_nom = dtau_sample / sub_steps;
    if (nst > 8 || nm > 64) return -1;  /* the fixed scratch below; the benchmark's trains are far smaller */
    double rot[16];
    for (int n = 0; n < nst; n++) { rot[n] = cos(0.5*omega[n]*h_nom); rot[nst+n] = sin(0.5*omega[n]*h_nom); }
    int ps = (int)ex_valid[1], pe = 2 - ps;
    int pre_ok = 0, x0_ok = 0;
    if (ex_valid[0] == 0) { excitation_at_phase(t, c, s, ex, ps, phase, turns, faulty); ex_valid[0] = 1; }
    int64_t cand[64], cand_mode[64]; double cand_sig[64];
    int n_cand = 0, early = 0;
    for (int64_t k = 0; k < n_samples; k++) {
        double base = sample_index[0]*dtau_sample;
        int64_t j = 0;
        while (j < sub_steps) {
            double target = j + 1 < sub_steps ? base + (j + 1)*h_nom : (sample_index[0] + 1)*dtau_sample;
            int is_event = 0;
            double t_ev = st[0] + (TWO_PI - phase[0])/omega[0];
            if (t_ev <= target) { target = t_ev; is_event = 1; }
            int64_t splits = 0;
            for (;;) {
                double h = target - st[0];
                if (h <= 1e-13*(1.0 + fabs(target))) break;
                if (fabs(h - h_nom) <= 1e-12*h_nom) h = h_nom;
                early = 0;
                pending[0] = 0;
                double hs;
                if (method == 0) {
                    hs = h;
                    prepare(t, h, h_nom, rot, c, s, ex, cm, sm, ce, se, phase, turns, faulty, pe);
                    rk4(t, h, u, v, ex, 0, w, pre, 0, ps, pe);
                    counters[C_TRIALS] += 1;
                } else {
                    if (!pre_ok) fill_frozen(t, ex, ps, act, off, pre);
                    pre_ok = 0;
                    rhs_frozen(t, u, v, pre, ps, w0);
                    if (!x0_ok) mesh_state(t, u, v, ex, ps, x0, xd0);
                    x0_ok = 0;
                    mesh_accel(t, w0, ex, ps, xdd0);
                    hs = h;
                    for (int l = 0; l < nm; l++)
                        if (gap(x0[l], mode[l], b) <= (fabs(xd0[l]) + 0.5*fabs(xdd0[l])*hs)*hs)
                            hs = predicted_exit(x0[l], xd0[l], xdd0[l], mode[l], b, hs);
                    if (h - hs <= window) hs = h;
                    if (hs < 1e-9*h_nom) hs = 1e-9*h_nom;  /* max(hs, 1e-9 h_nom) */
                    int graze = -1;
                    for (;;) {
                        prepare(t, hs, h_nom, rot, c, s, ex, cm, sm, ce, se, phase, turns, faulty, pe);
                        fill_frozen(t, ex, MID, act, off, pre);
                        fill_frozen(t, ex, pe, act, off, pre);
                        rk4(t, hs, u, v, ex, 1, w, pre, 1, ps, pe);
                        counters[C_TRIALS] += 1;
                        mesh_state(t, w8, w9, ex, pe, x1, xd1);
                        n_cand = 0;
                        if (splits >= max_splits) break;
                        double frac = 1.0; int which = -1;
                        for (int l = 0; l < nm; l++) {
                            if (gap(x1[l], mode[l], b) <= fabs(xd1[l])*window) {
                                double sig; int nmode = exit_(x1[l], xd1[l], mode[l], b, window, &sig);
                                if (nmode == 2) {
                                    double f = crossing(x0[l], xd0[l], x1[l], xd1[l], hs, mode[l], region(x1[l], b), b, 0.0);
                                    if (f < frac) { frac = f; which = l; }
                                } else if (nmode != mode[l]) {
                                    cand[n_cand] = l; cand_mode[n_cand] = nmode; cand_sig[n_cand] = sig; n_cand++;
                                }
                            }
                        }
                        if (n_cand > 0) {
                            mesh_accel(t, w3, ex, pe, xdd1);
                            int kept = 0;
                            for (int i = 0; i < n_cand; i++) {
                                int l = cand[i];
                                double sig = refine_sigma(x1[l], xd1[l], xdd1[l], mode[l], cand_mode[i], b, cand_sig[i], window);
                                if (sig == sig) { cand[kept] = l; cand_mode[kept] = cand_mode[i]; cand_sig[kept] = sig; kept++; }
                                else if (cand_sig[i] > 0.0) {
                                    double f = crossing(x0[l], xd0[l], x1[l], xd1[l], hs, mode[l], region(x1[l], b), b, 0.0);
                                    if (f < frac) { frac = f; which = l; }
                                }
                            }
                            n_cand = kept;
                        }
                        if (which < 0) break;
                        splits++;
                        counters[C_CROSSINGS] += 1;
                        if (frac*hs <= 1e-12*(1.0 + hs)) { graze = which; break; }
                        hs = frac*hs;
                    }
                    if (graze >= 0) {
                        counters[C_GRAZES] += 1;
                        int r = region(x1[graze], b);
                        int nmode = mode[graze] != 0 ? 0 : r;
                        mode[graze] = nmode; act[graze] = nmode != 0 ? 1.0 : 0.0; off[graze] = nmode*b;
                        continue;
                    }
                }
                counters[C_STEPS] += 1;
                for (int q = 0; q < nbod; q++) { u[q] = w8[q]; v[q] = w9[q]; }
                for (int n = 0; n < nst; n++) { c[n] = ce[n]; s[n] = se[n]; phase[n] += omega[n]*hs; }
                { int tmp = ps; ps = pe; pe = tmp; }
                ex_valid[1] = ps;
                pre_ok = 1;
                if (method == 1) {
                    for (int l = 0; l < nm; l++) { x0[l] = x1[l]; xd0[l] = xd1[l]; }
                    x0_ok = 1;
                    if (splits >= max_splits) {
                        n_cand = 0;
                        for (int l = 0; l < nm; l++) {
                            int r = region(x1[l], b);
                            pre_ok = 0;
                            if (r != mode[l]) { mode[l] = r; act[l] = r != 0 ? 1.0 : 0.0; off[l] = r*b; }
                        }
                    }
                    for (int i = 0; i < n_cand; i++) if (cand_sig[i] >= 0.0) {
                        int l = cand[i];
                        switch_kick(t, l, mode[l], cand_mode[i], EX(ps,KAP,l), EX(ps,KD,l), xd1[l], xdd1[l], cand_sig[i], u, v);
                        counters[C_KICKS] += 1;
                    }
                    double report_gap = 0.0;
                    if (n_cand > 0) {
                        double t_end = st[0] + hs;
                        double next_sample = (sample_index[0] + 1)*dtau_sample;
                        if (next_sample - t_end <= 1e-12*(1.0 + t_end)) next_sample += dtau_sample;
                        double gap_ev = (TWO_PI - phase[0])/omega[0];
                        if (gap_ev <= 1e-12) gap_ev += TWO_PI/omega[0];
                        report_gap = next_sample - t_end < gap_ev ? next_sample - t_end : gap_ev;
                    }
                    for (int i = 0; i < n_cand; i++) {
                        if (cand_sig[i] < 0.0 && -cand_sig[i] >= report_gap) cand_mode[i] = mode[cand[i]];
                        else if (cand_sig[i] < 0.0) {
                            if (!early) { early = 1; for (int q = 0; q < nbod; q++) { w8[q] = u[q]; w9[q] = v[q]; } }
                            int l = cand[i];
                            pending[1 + pending[0]] = l; pending[1 + nm + pending[0]] = mode[l]; pending[0]++;
                            switch_kick(t, l, mode[l], cand_mode[i], EX(ps,KAP,l), EX(ps,KD,l), xd1[l], xdd1[l], cand_sig[i], u, v);
                            counters[C_KICKS] += 1;
                        }
                    }
                    if (n_cand > 0) x0_ok = 0;
                    for (int i = 0; i < n_cand; i++) {
                        int l = cand[i]; int nmode = cand_mode[i];
                        mode[l] = nmode; act[l] = nmode != 0 ? 1.0 : 0.0; off[l] = nmode*b;
                        fill_frozen_mesh(t, ex, ps, l, act, off, pre);
                    }
                }
                if (hs == h) break;
                st[0] += hs;
            }
            st[0] = target;
            if (is_event) {
                pre_ok = 0; x0_ok = 0;
                phase[0] = 0.0; turns[0] += 1; c[0] = 1.0; s[0] = 0.0;
                excitation_at_phase(t, c, s, ex, ps, phase, turns, faulty);
                if (n_ev < ev_cap) {
                    ev_tau[n_ev] = st[0];
                    mesh_state(t, early ? w8 : u, early ? w9 : v, ex, ps, ev_x + n_ev*nc, ev_xd + n_ev*nc);
                    n_ev++;
                } else status = 2;
            } else j++;
        }
        sample_index[0] += 1;
        st[0] = sample_index[0]*dtau_sample;
        for (int n = 0; n < nst; n++) if (phase[n] >= TWO_PI) {
            double whole = floor(phase[n]/TWO_PI);
            phase[n] -= TWO_PI*whole; turns[n] += (int64_t)whole;
        }
        if ((sample_index[0] & (RESYNC - 1)) == 0) {
            pre_ok = 0; x0_ok = 0;
            for (int n = 0; n < nst; n++) { c[n] = cos(phase[n]); s[n] = sin(phase[n]); }
            excitation_at_phase(t, c, s, ex, ps, phase, turns, faulty);
        }
        out_tau[k] = st[0];
        for (int n = 0; n < nst; n++) {
            out_phase[k*nst+n] = phase[n]; out_cs[k*nst+n] = c[n]; out_cs[n_samples*nst + k*nst+n] = s[n]; out_turns[k*nst+n] = turns[n];
        }
        mesh_state(t, early ? w8 : u, early ? w9 : v, ex, ps, out_x + k*nc, out_xd + k*nc);
        for (int l = 0; l < nc; l++)
            if (!(fabs(out_x[k*nc+l]) <= divergence_limit && fabs(out_xd[k*nc+l]) <= divergence_limit)) {
                ret[0] = n_ev; ret[1] = 1; return k + 1;
            }
    }
    ret[0] = n_ev; ret[1] = status;
    return n_samples;
}
