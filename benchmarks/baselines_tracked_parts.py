"""The hand-written tracked vehicle (benchmarks/baselines_tracked.py) cut into its parts, in numba.

``baselines_tracked.numba_kernels`` holds the right-hand side as one monolithic kernel; this
module repeats its equations part by part (same expressions, same order, same constant
vector ``TrackedConstants.flat``) so that each part can be timed alone against the same
part of trackjax (benchmarks/tracked_parts.py). Every kernel loops serially over B seeds
(``parallel=False``), seed-major arrays (B, 6) / (B,) / (B, S):

* ``kinematics(c, f, s, i)``: stroke s and lever ratio i = ds/df from the travel f;
* ``track(c, x, f, fd, z, th, vz, vth, w, vw, su, sv, t, qf, aspan)``: loop length and
  its gradient, tension T, track forces Q = -n T dL/df, jumping-span acceleration;
* ``units(c, s, sd, dv, q, temp, force, rdv, rq, rtemp)``: the HPS unit force and the
  rates of its states (the unit mode's flags frozen in as in ``numba_kernels``);
* ``contact(c, q, qd, w, vw, fc, gap)``: pad force n F_c and track-wheel gap D;
* ``outputs(c, x, wl, y, q, qd, gap, fdyn, jump)``: what ``metric_numba_rk4`` computes at
  a sample: the whole right-hand side (for F_c and W), then D and F - W_i;
* ``vector_field(c, x, y, q, qd, dy)``: the monolithic right-hand side for B states.
"""

from __future__ import annotations

import math

import numpy as np
from baselines_tracked import IDX, numba_kernels

__all__ = ["part_kernels"]

_PARTS = {}


def part_kernels(flags=(False, False, False)):
    """{name: njit function} of the parts (module doc), compiled lazily once per unit mode."""
    flags = tuple(bool(v) for v in flags)
    if flags in _PARTS:
        return _PARTS[flags]
    import numba

    OIL, CAV, THERM = flags
    STATEFUL = OIL or THERM
    rhs = numba_kernels(flags)[0]
    ix = IDX
    opts = dict(error_model="numpy", cache=False)

    @numba.njit(inline="always", **opts)
    def softplus(x, eps):
        t = x / eps
        return eps * (max(t, 0.0) + math.log1p(math.exp(-abs(t))))

    @numba.njit(inline="always", **opts)
    def sigmoid(x, eps):
        return 0.5 * (1.0 + math.tanh(0.5 * x / eps))

    @numba.njit(inline="always", **opts)
    def safe_pow(x, p):
        return math.exp(p * math.log(x)) if x > 0.0 else 0.0

    N = ix["n"]
    SA0, ARMR, RS, PHI, AX, AY, LEN0, LIM = (ix["sin_a0"], ix["arm_r"], ix["rs"], ix["phi"],
                                             ix["ax"], ix["ay"], ix["len0"], ix["asin_lim"])
    AREA, P0, V0, NG, PATM = ix["area"], ix["p0"], ix["v0"], ix["n_gas"], ix["p_atm"]
    TA, TD, NU, REC, REW, LAMC, TURBC = (ix["tube_a"], ix["tube_d"], ix["nu"], ix["re_crit"],
                                         ix["re_w"], ix["lam_c"], ix["turb_c"])
    FP, FR, MU1, MU2, VTR1, VTR2, VEPS = (ix["f_piston"], ix["f_rod"], ix["mu1"], ix["mu2"],
                                          ix["vtr1"], ix["vtr2"], ix["v_eps"])
    SMAX, KST, CST, WST = ix["s_max"], ix["k_stop"], ix["c_stop"], ix["w_stop"]
    KP, CP, EPSC, EPSD = ix["kp"], ix["cp"], ix["eps_c"], ix["eps_d"]
    T0, KT, CT, EPST, FDX, FDY, RDX, RDY = (ix["t0"], ix["k_t"], ix["c_t"], ix["eps_t"],
                                            ix["f_dx"], ix["f_dy"], ix["r_dx"], ix["r_dy"])
    LST, LS, MW, CW, XS, KSP, ZST, THST, WKST = (ix["l_st"], ix["l_s"], ix["m_w"], ix["c_w"],
                                                 ix["x_s"], ix["k_span"], ix["z_st"],
                                                 ix["th_st"], ix["w_k_st"])
    BETA, VC, DVREF, PCAV, WCAV, INERT = (ix["beta"], ix["v_c"], ix["dv_ref"], ix["p_cav"],
                                          ix["w_cav"], ix["inert"])
    TAU, GAM, TW, TCH = ix["tau"], ix["gamma"], ix["t_w"], ix["t_charge"]

    @numba.njit(**opts)
    def kinematics(c, f, s_out, i_out):
        for b in range(f.shape[0]):
            for i in range(f.shape[1]):
                xa = c[SA0] + f[b, i] / c[ARMR]
                dxa = 1.0
                if xa > c[LIM]:
                    xa, dxa = c[LIM], 0.0
                elif xa < -c[LIM]:
                    xa, dxa = -c[LIM], 0.0
                a = math.asin(xa) + c[PHI]
                px = c[RS] * math.cos(a)
                py = c[RS] * math.sin(a)
                ddx = px - c[AX]
                ddy = py - c[AY]
                length = math.sqrt(ddx * ddx + ddy * ddy)
                s_out[b, i] = c[LEN0] - length
                i_out[b, i] = (-((-ddx * py + ddy * px) / length) * dxa
                               / (c[ARMR] * math.sqrt(1.0 - xa * xa)))

    @numba.njit(**opts)
    def track(c, x, f, fd, z, th, vz, vth, w, vw, su, sv, t_out, qf_out, aspan_out):
        nw = x.shape[0]
        n = c[N]
        grad = np.empty(nw)
        k = int(c[KSP])
        xs = c[XS]
        for b in range(f.shape[0]):
            for i in range(nw):
                grad[i] = 0.0
            loop = 0.0
            for i in range(nw - 1):
                dxs = x[i] - x[i + 1]
                dff = f[b, i + 1] - f[b, i]
                ell = math.sqrt(dxs * dxs + dff * dff)
                loop += ell
                sn = dff / ell
                grad[i] -= sn
                grad[i + 1] += sn
            rise_f = c[FDY] - f[b, 0]
            rise_r = c[RDY] - f[b, nw - 1]
            ell_f = math.sqrt(c[FDX] * c[FDX] + rise_f * rise_f)
            ell_r = math.sqrt(c[RDX] * c[RDX] + rise_r * rise_r)
            grad[0] -= rise_f / ell_f
            grad[nw - 1] -= rise_r / ell_r
            loop += ell_f + ell_r
            lrate = 0.0
            for i in range(nw):
                lrate += grad[i] * fd[b, i]
            t = softplus(c[T0] + c[KT] * (loop - c[LST]) + c[CT] * lrate, c[EPST])
            for i in range(nw):
                qf_out[b, i] = -n * t * grad[i]
            t_out[b] = t
            ch = 0.5 * (z[b] - c[ZST] + xs * (th[b] - c[THST]) + w[b, k] - c[WKST])
            chd = 0.5 * (vz[b] + xs * vth[b] + vw[b, k])
            jump = su[b] - ch
            aspan_out[b] = (-(4.0 * t / c[LS]) * jump - c[CW] * (sv[b] - chd)) / c[MW]

    @numba.njit(**opts)
    def units(c, s_in, sd_in, dv_in, q_in, temp_in, force, rdv, rq, rtemp):
        area = c[AREA]
        for b in range(s_in.shape[0]):
            for i in range(s_in.shape[1]):
                s = s_in[b, i]
                sd = sd_in[b, i]
                dvol = 0.0
                temp = 0.0
                if OIL:
                    dvol = dv_in[b, i]
                    qf = q_in[b, i]
                    xg = area * s - (dvol - c[DVREF])
                else:
                    qf = area * sd
                    xg = area * s
                vg = c[V0] - xg
                if THERM:
                    temp = temp_in[b, i]
                    pg = c[P0] * (c[V0] / vg) * (temp / c[TCH])
                else:
                    pg = c[P0] * safe_pow(c[V0] / vg, c[NG])
                v = qf / c[TA]
                re = abs(v) * c[TD] / c[NU]
                bl = sigmoid(re - c[REC], c[REW])
                dp = (1.0 - bl) * c[LAMC] * v + bl * c[TURBC] * v * safe_pow(abs(v), 0.75)
                veps = c[VEPS]
                av = math.sqrt(sd * sd + veps * veps) - veps
                smin1 = av - softplus(av - c[VTR1], veps)
                smin2 = av - softplus(av - c[VTR2], veps)
                mag = ((1.0 - c[MU1] * smin1 / c[VTR1]) * c[FP]
                       + (1.0 - c[MU2] * smin2 / c[VTR2]) * c[FR])
                fric = math.tanh(sd / veps) * mag
                ws = c[WST]
                stop_end = (c[KST] * (softplus(-s, ws) - softplus(s - c[SMAX], ws))
                            - c[CST] * sd * (sigmoid(s - c[SMAX], ws) + sigmoid(-s, ws)))
                if STATEFUL or CAV:
                    if OIL:
                        plin = c[PATM] + c[BETA] * dvol / c[VC]
                    else:
                        plin = pg + dp
                    pc = c[PCAV] + softplus(plin - c[PCAV], c[WCAV]) if CAV else plin
                    fh = (pc - c[PATM]) * area
                else:
                    pc = 0.0
                    fh = (pg - c[PATM]) * area + dp * area
                force[b, i] = fh + fric - stop_end
                if OIL:
                    rdv[b, i] = area * sd - qf
                    rq[b, i] = (pc - pg - dp) / c[INERT]
                if THERM:
                    heat = (c[TW] - temp) / c[TAU]
                    rtemp[b, i] = heat - (c[GAM] - 1.0) * temp * (-qf) / vg

    @numba.njit(**opts)
    def contact(c, q, qd, w, vw, fc, gap):
        n = c[N]
        kp = c[KP]
        for b in range(q.shape[0]):
            for i in range(q.shape[1]):
                delta = q[b, i] - w[b, i]
                fc[b, i] = n * softplus(kp * delta + c[CP] * (qd[b, i] - vw[b, i]),
                                        kp * c[EPSC])
                gap[b, i] = softplus(-delta, c[EPSD])

    @numba.njit(**opts)
    def outputs(c, x, wl, y, q, qd, gap, fdyn, jump):
        nw = x.shape[0]
        dy = np.empty(y.shape[1])
        f, fd, fs, fc, grad = (np.empty(nw), np.empty(nw), np.empty(nw), np.empty(nw),
                               np.empty(nw))
        for b in range(y.shape[0]):
            jump[b] = rhs(c, x, y[b], q[b], qd[b], dy, f, fd, fs, fc, grad)
            for i in range(nw):
                gap[b, i] = softplus(y[b, 4 + i] - q[b, i], c[EPSD])
                fdyn[b, i] = fc[i] / c[N] - wl[i]

    @numba.njit(**opts)
    def vector_field(c, x, y, q, qd, dy):
        nw = x.shape[0]
        f, fd, fs, fc, grad = (np.empty(nw), np.empty(nw), np.empty(nw), np.empty(nw),
                               np.empty(nw))
        for b in range(y.shape[0]):
            rhs(c, x, y[b], q[b], qd[b], dy[b], f, fd, fs, fc, grad)

    _PARTS[flags] = dict(kinematics=kinematics, track=track, units=units, contact=contact,
                         outputs=outputs, vector_field=vector_field)
    return _PARTS[flags]
