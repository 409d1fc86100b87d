"""The fixed-step integrator of the three water lines: the inherently sequential hot loop.

Each line is the same physics with its own parameters (`params.line_vectors`):

    human master (x_h) --+                                    +--> slave piston x_s
                         +-- master node P_m --[R, I, delay]--+    (stick/slip seal,
    motor master (x_m) --+   (wall + air)                       slave node P_s  leak,
                                                                    (wall + air)   load)

Masters add volumes at the master node (multi-master network). The line is a chain of
lumped sections (Poiseuille resistance, water inertance, tube-wall compliance), so the
transport delay L/c and the loss of bandwidth with length emerge from it, passively.
Trapped air at both ends makes the node compliances pressure dependent (isothermal).
Pistons are quasi-static (their mass is negligible beside the water column's), so
friction is Karnopp-style stick/slip solved implicitly with the node pressure: stable for
any line length at 0.1 ms. Besides a steady viscous drag b v, a slave may carry an
unsteady damping -b_u (v - v_lp), v_lp its velocity low-passed over a memory tau_u: it
damps changes of speed (the water column's slosh) and vanishes at constant speed.

`run_block` is compiled with numba when available; `run_block_py` is the same code in
plain Python (the benchmark's baseline and a fallback).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from mrlab.sim.params import (
    LOAD_CONTACT,
    LOAD_MEMBRANE,
    LOAD_SPRING,
    P_AH,
    P_AM,
    P_AS,
    P_B,
    P_BU,
    P_CWM,
    P_CWS,
    P_DMG,
    P_FC,
    P_FCR,
    P_FCUT,
    P_FP,
    P_FS,
    P_HB,
    P_HD,
    P_HDB,
    P_HFC,
    P_HK,
    P_HM,
    P_HV,
    P_I,
    P_IMP,
    P_KFF,
    P_KP,
    P_KPP,
    P_LEAKN,
    P_LEAKP,
    P_LOADK,
    P_LOADMODE,
    P_LOADX0,
    P_MC,
    P_MK,
    P_MK2,
    P_MU,
    P_PATM,
    P_R,
    P_RIP,
    P_RIPK,
    P_RIPPH1,
    P_RIPPH2,
    P_TU,
    P_VAM,
    P_VAS,
    P_VMAX,
    P_XMAX,
)

# State layout, one row per line.
S_XH, S_XM, S_PM, S_Q, S_PS, S_XS, S_VS, S_STUCK, S_HSTUCK = 0, 1, 2, 3, 4, 5, 6, 7, 8
S_PUNCT, S_DMG, S_FLOAD, S_FH, S_HPREV, S_RPREV, S_VH, S_VM, S_HEAD, S_FPREV = 9, 10, 11, 12, 13, 14, 15, 16, 17, 18
S_VLP = 19  # slave velocity low-passed over the unsteady damping's memory
S_XI = 20  # the operator's correction of the hand's set-point (hand impedance, position input)
NS = 21

# Output layout, (n, line, field).
O_XH, O_XM, O_PM, O_PS, O_XS, O_FLOAD, O_FH, O_DEFL, O_PUNCT, O_VS = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
NO = 10

# Input modes.
HUMAN_POSITION, HUMAN_FORCE = 0.0, 1.0

# Seal friction along the stroke: 1 + ripple (w1 sin(k x + a) + w2 sin(K2 k x + b)); its sd
# over a stroke is ripple * sqrt((w1^2 + w2^2) / 2) (the twin's model-error budget for it)
RIPPLE_W1, RIPPLE_W2, RIPPLE_K2 = 0.7, 0.3, 2.3
RIPPLE_SD_PER_AMPLITUDE = math.sqrt((RIPPLE_W1 ** 2 + RIPPLE_W2 ** 2) / 2.0)


def new_state(n_segments: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Zeroed state (3, NS), line node pressures (3, n+1) and section flows (3, n)."""
    if n_segments < 2:
        raise ValueError(f"n_segments must be >= 2, got {n_segments}")
    state = np.zeros((3, NS))
    state[:, S_STUCK] = 1.0
    state[:, S_HSTUCK] = 1.0
    return state, np.zeros((3, n_segments + 1)), np.zeros((3, n_segments))


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


_Array = NDArray[np.float64]


def run_block_py(state: _Array, lp: _Array, lq: _Array, p: _Array, dt: float, sub: int, hum: _Array, hmode: _Array,
                 mref: _Array, pref: _Array, ploop: _Array, out: _Array) -> None:
    """Advance every line by len(hum) output steps of `sub` substeps of `dt` seconds.

    hum (n, 3): human master position (m) or force (N, + pushes fluid) per `hmode` (n, 3);
    mref (n, 3): motor master position setpoints (m); pref (n, 3): pressure setpoints (Pa);
    ploop (n, 3): 1 = motor in pressure loop, 0 = position loop. Writes out (n, 3, NO).
    """
    n = hum.shape[0]
    nseg = lq.shape[1]
    dt_out = dt * sub
    for i in range(p.shape[0]):  # every line given (the twin passes one)
        a_s = p[i, P_AS]
        a_h = p[i, P_AH]
        a_m = p[i, P_AM]
        patm = p[i, P_PATM]
        loadmode = int(p[i, P_LOADMODE])
        xmax = p[i, P_XMAX]
        for k in range(n):
            hcmd = hum[k, i]
            hprev = state[i, S_HPREV]
            rcmd = mref[k, i]
            rprev = state[i, S_RPREV]
            vref = (rcmd - rprev) / dt_out
            for j in range(sub):
                frac = (j + 1.0) / sub
                pm = state[i, S_PM]
                ps = state[i, S_PS]
                q = state[i, S_Q]
                # node compliances: wall + isothermal trapped air
                pm_abs = max(pm + patm, 0.05 * patm)
                ps_abs = max(ps + patm, 0.05 * patm)
                c_m = p[i, P_CWM] / nseg + p[i, P_VAM] * patm / (pm_abs * pm_abs)
                c_s = p[i, P_CWS] / nseg + p[i, P_VAS] * patm / (ps_abs * ps_abs)
                # motor master servo
                xm = state[i, S_XM]
                if ploop[k, i] > 0.5:
                    vm = -p[i, P_KPP] * (pm - pref[k, i])
                else:
                    r = rprev + frac * (rcmd - rprev)
                    vm = p[i, P_KFF] * vref + p[i, P_KP] * (r - xm)
                vmax = p[i, P_VMAX]
                if vm > vmax:
                    vm = vmax
                elif vm < -vmax:
                    vm = -vmax
                # human master
                xh = state[i, S_XH]
                if hmode[k, i] > 0.5:
                    # force input: quasi-static piston, implicit in the master pressure
                    pm_pred = pm + dt * (a_m * vm - q) / c_m
                    net = hcmd - a_h * pm_pred
                    fc = p[i, P_HFC]
                    # the operator's hand gives way as the handle moves (damping P_HD): the
                    # handle's load cell reads the intended push less that
                    if abs(net) > fc:
                        vh = (net - _sign(net) * fc) / (p[i, P_HB] + p[i, P_HD] + a_h * a_h * dt / c_m)
                    else:
                        vh = 0.0
                    state[i, S_FH] = hcmd - p[i, P_HD] * vh
                elif p[i, P_HM] > 0.0:
                    # position input through the operator's hand: mass, stiffness and damping
                    # about a set-point the operator corrects towards the intended position
                    # (rate P_HV, beyond a perception threshold P_HDB), so the handle gives way to line pressure at seconds' scale
                    # and below, not at DC; the master's friction acts on it. Implicit in the
                    # master pressure and in the friction (stick when the net force is below it).
                    target = hprev + frac * (hcmd - hprev)
                    k_h = p[i, P_HK]
                    b_h = p[i, P_HD]
                    m_h = p[i, P_HM]
                    vt = (hcmd - hprev) / dt_out
                    xset = target + state[i, S_XI]
                    pm_pred = pm + dt * (a_m * vm - q) / c_m
                    num = m_h * state[i, S_VH] / dt + k_h * (xset - xh) + b_h * vt - a_h * pm_pred
                    fc = p[i, P_HFC]
                    if abs(num) > fc:
                        vh = (num - _sign(num) * fc) / (m_h / dt + k_h * dt + b_h + p[i, P_HB] + a_h * a_h * dt / c_m)
                    else:
                        vh = 0.0
                    state[i, S_FH] = k_h * (xset - xh - vh * dt) + b_h * (vt - vh)
                    err = target - xh  # corrected only beyond what the operator perceives (P_HDB)
                    if err > p[i, P_HDB]:
                        state[i, S_XI] += dt * p[i, P_HV] * (err - p[i, P_HDB])
                    elif err < -p[i, P_HDB]:
                        state[i, S_XI] += dt * p[i, P_HV] * (err + p[i, P_HDB])
                else:
                    target = hprev + frac * (hcmd - hprev)
                    vh = (target - xh) / dt
                vm_dx = vm * dt
                if abs(xm + vm_dx) > xmax:
                    vm = 0.0
                    vm_dx = 0.0
                xh = xh + vh * dt
                xm = xm + vm_dx
                pm = pm + dt * (a_h * vh + a_m * vm - q) / c_m
                if pm < -0.95 * patm:
                    pm = -0.95 * patm
                # line: n_seg lumped sections (resistance implicit, inertance explicit);
                # node 0 is the master node, node n_seg the slave node. Passive, and the
                # wave delay L/c emerges from the sections.
                r_seg = p[i, P_R] / nseg
                i_seg = p[i, P_I] / nseg
                lp[i, 0] = pm
                lp[i, nseg] = ps
                for s in range(nseg):
                    lq[i, s] = (lq[i, s] + dt / i_seg * (lp[i, s] - lp[i, s + 1])) / (1.0 + dt * r_seg / i_seg)
                c_int = 2.0 * p[i, P_CWS] / nseg
                for s in range(1, nseg):
                    lp[i, s] += dt * (lq[i, s - 1] - lq[i, s]) / c_int
                q = lq[i, 0]
                q_del = lq[i, nseg - 1]
                # slave load: elastic part (implicit via tangent stiffness) and tissue friction
                xs = state[i, S_XS]
                vs_prev = state[i, S_VS]
                f_el = 0.0
                k_t = 0.0
                f_tis = 0.0
                c_load = 0.0
                if loadmode == LOAD_SPRING:
                    k_t = p[i, P_LOADK]
                    f_el = k_t * (xs - p[i, P_LOADX0])
                elif loadmode == LOAD_CONTACT:
                    if xs > p[i, P_LOADX0]:
                        k_t = p[i, P_LOADK]
                        f_el = k_t * (xs - p[i, P_LOADX0])
                elif loadmode == LOAD_MEMBRANE:
                    d = xs - p[i, P_LOADX0]
                    if state[i, S_PUNCT] < 0.5:
                        if d > 0.0:
                            k_t = p[i, P_MK] + 2.0 * p[i, P_MK2] * d
                            f_el = p[i, P_MK] * d + p[i, P_MK2] * d * d
                            c_load = p[i, P_MC]
                            ftot = f_el + c_load * vs_prev
                            state[i, S_DMG] += p[i, P_DMG] * abs(ftot - state[i, S_FPREV])
                            state[i, S_FPREV] = ftot
                            if f_el >= p[i, P_FP] * max(1.0 - state[i, S_DMG], 0.0):
                                state[i, S_PUNCT] = 1.0
                                f_el = 0.0
                                k_t = 0.0
                                c_load = 0.0
                        else:
                            state[i, S_FPREV] = 0.0
                    if state[i, S_PUNCT] > 0.5 and d > 0.0:
                        f_tis = p[i, P_FCUT] + p[i, P_MU] * d
                # seal friction with variability along the stroke
                rip = 1.0 + p[i, P_RIP] * (
                    RIPPLE_W1 * math.sin(p[i, P_RIPK] * xs + p[i, P_RIPPH1])
                    + RIPPLE_W2 * math.sin(RIPPLE_K2 * p[i, P_RIPK] * xs + p[i, P_RIPPH2])
                )
                fc = p[i, P_FC] * rip + f_tis
                fs = p[i, P_FS] * rip + f_tis
                leak_g = p[i, P_LEAKP] if ps > 0.0 else p[i, P_LEAKN]
                inflow = q_del - leak_g * ps
                # predicted drive with the slave stuck; the unsteady damping -b_u (v - v_lp)
                # (zero at constant speed) adds b_u v_lp to it
                ps_stuck = ps + dt * inflow / c_s
                b_u = p[i, P_BU]
                drive = a_s * ps_stuck - f_el + b_u * state[i, S_VLP]
                stuck = state[i, S_STUCK] > 0.5
                if stuck and abs(drive) > fs:
                    stuck = False
                vs = 0.0
                if not stuck:
                    if abs(drive) > fc:
                        sgn = _sign(drive)
                        vs = (drive - sgn * fc) / (p[i, P_B] + b_u + c_load + k_t * dt + a_s * a_s * dt / c_s)
                        if vs * sgn < 0.0:
                            vs = 0.0
                            stuck = True
                    else:
                        stuck = True
                xs_new = xs + vs * dt
                if xs_new > xmax:
                    xs_new = xmax
                    vs = (xs_new - xs) / dt
                    stuck = True
                elif xs_new < -xmax:
                    xs_new = -xmax
                    vs = (xs_new - xs) / dt
                    stuck = True
                ps = ps + dt * (inflow - a_s * vs) / c_s
                if ps < -0.95 * patm:
                    ps = -0.95 * patm
                # load force seen by a load cell on the needle / slave rod
                if f_tis > 0.0:
                    if stuck:
                        fl = a_s * ps - f_el
                        if fl > f_tis:
                            fl = f_tis
                        elif fl < -f_tis:
                            fl = -f_tis
                    else:
                        fl = _sign(vs) * f_tis
                    state[i, S_FLOAD] = fl
                else:
                    state[i, S_FLOAD] = f_el + k_t * vs * dt + c_load * vs
                if hmode[k, i] < 0.5 and p[i, P_HM] <= 0.0:
                    state[i, S_FH] = a_h * pm + p[i, P_HFC] * _sign(vh) + p[i, P_HB] * vh
                state[i, S_XH] = xh
                state[i, S_XM] = xm
                state[i, S_PM] = pm
                state[i, S_Q] = q
                state[i, S_PS] = ps
                state[i, S_XS] = xs_new
                state[i, S_VS] = vs
                state[i, S_VLP] += dt * (vs - state[i, S_VLP]) / p[i, P_TU]
                state[i, S_STUCK] = 1.0 if stuck else 0.0
                state[i, S_VH] = vh
                state[i, S_VM] = vm
            state[i, S_HPREV] = hcmd
            state[i, S_RPREV] = rcmd
            fload = state[i, S_FLOAD]
            defl = 0.0
            if loadmode == LOAD_MEMBRANE and fload > 0.0:
                fr = min(fload / p[i, P_FCR], 0.9)
                defl = p[i, P_IMP] * fr / (1.0 - fr)
            out[k, i, O_XH] = state[i, S_XH]
            out[k, i, O_XM] = state[i, S_XM]
            out[k, i, O_PM] = state[i, S_PM]
            out[k, i, O_PS] = state[i, S_PS]
            out[k, i, O_XS] = state[i, S_XS]
            out[k, i, O_FLOAD] = fload
            out[k, i, O_FH] = state[i, S_FH]
            out[k, i, O_DEFL] = defl
            out[k, i, O_PUNCT] = state[i, S_PUNCT]
            out[k, i, O_VS] = state[i, S_VS]


# (state, lp, lq, p, dt, sub, hum, hmode, mref, pref, ploop, out): `run_block_py`'s signature
RunBlock = Callable[[_Array, _Array, _Array, _Array, float, int, _Array, _Array, _Array, _Array, _Array, _Array], None]
run_block: RunBlock

try:  # numba: ~3 orders of magnitude over the Python loop; cached on disk after first use
    import numba

    _sign = numba.njit(cache=True, inline="always")(_sign)
    run_block = numba.njit(cache=True)(run_block_py)
    # keep the pure-Python version usable (it calls the jitted _sign, fine from Python)
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    run_block = run_block_py
    HAVE_NUMBA = False
