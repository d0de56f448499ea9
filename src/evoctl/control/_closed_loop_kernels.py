"""Numba kernels of the closed loop "decoupled PID + linear model" and its ITAE (eq. 9).

The plant is the zero-order-hold discretisation of the linear model, in deviation coordinates
around hover (gravity is cancelled in the linear model, so the PID integral starts at 0). Each
axis is a damped double integrator driven by both voltages, so the exact discrete model is::

    theta[k+1]  = theta[k] + a01p theta_dot[k] + g11 Up[k] + g12 Uy[k]
    theta_dot'  =            a11p theta_dot[k] + b11 Up[k] + b12 Uy[k]
    psi[k+1]    = psi[k]   + a01y psi_dot[k]   + g21 Up[k] + g22 Uy[k]
    psi_dot'    =            a11y psi_dot[k]   + b21 Up[k] + b22 Uy[k]

with the twelve coefficients packed, in this order, in the ``plant`` array (:data:`N_PLANT`):
``[a01p, a11p, g11, g12, b11, b12, a01y, a11y, g21, g22, b21, b22]`` (the non-zero entries of
``Ad`` and ``Bd`` of :func:`evoctl.models.discretize`). Two kinds of disturbance act on the plant
besides the PID's voltages ``u``: a load step ``d`` (V) added to both motor voltages from sample
``k_dist`` on (through the whole input matrix), and torque pushes on one axis each, for a few
samples, expressed as the voltage of that axis' own motor that gives the same torque (through the
column ``g11, b11`` for pitch, ``g22, b22`` for yaw only): a push on pitch reaches yaw only through
the PID's reaction, as a push on the rig does.

The PID does not see the true angles but what a rig's sensors give (noise-aware tuning): the
encoder reading ``q floor(theta / q)`` (whole counts of ``q`` rad from the hover angle, as
:func:`evoctl.plants._kernels.quantize`; ``q = 0`` for exact angles) plus the measurement noise
``n[k]`` of the ``noise`` array (n_steps, 2) (rad), one sequence shared by every candidate so that
the fitness stays a deterministic function of the gains. At every sample ``k`` the PID law of
:func:`evoctl.control._kernels.pid_step` (eq. 6-8 with conditional-integration anti-windup and
the clamp of the integral voltage) turns the measured errors ``e = r - y_meas`` into the voltages
``u``, which act over the sample. The ITAE counts the true errors ``r - theta``. The fitness adds
the control variation, ``w_du Ts sum_k (|u_p[k] - u_p[k-1]| + |u_y[k] - u_y[k-1]|)`` with
``u[-1] = 0`` (the settled hover), so that gains that turn sensor noise into voltage chatter pay
for it. The batch kernel inlines that
law in a structure-of-arrays form, expression for expression, so that it gives the same numbers
to the last bit as a loop over :func:`pid_step` (:func:`simulate_kernel` is such a loop; the
tests compare both). The batch kernel keeps the time loop outside and the candidates inside, so
that LLVM vectorises across candidates (AVX2: four candidates per instruction); the law is
written without short-circuit logic for the same reason.

The scenario is packed in a float64 array ``scen`` (:data:`N_SCEN`), see the ``S_*`` indices.

Divergence: every ``check_every`` samples the errors are compared with a bound; a candidate beyond
it (or not finite) stops being simulated and gets the finite fitness
``DIVERGED * (2 - k / n_steps)``, where ``k`` is the number of samples simulated when it was
found: it is worse than any candidate that survives, and ranks by how long it survived.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 6-9. Quanser, ``HELI_2D_ABCD_eqns.m`` (the linear model).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from evoctl._jit import njit
from evoctl.control._kernels import D_FILT, E_PREV, N_STATE, PRIMED, U_LAST, Z, pid_step

N_PLANT = 12
"""Length of the ``plant`` coefficient array."""

# Layout of the scenario array.
S_TS = 0  # sample period (s)
S_N = 1  # samples simulated
S_REF_P, S_REF_Y = 2, 3  # reference steps (rad), held from sample 0 on
S_LO_P, S_HI_P, S_LO_Y, S_HI_Y = 4, 5, 6, 7  # voltage limits, deviation from the trim (V)
S_TF_P, S_TF_Y = 8, 9  # derivative filter time constants (s), 0 for eq. 6 exactly
S_W_P, S_W_Y = 10, 11  # weights of |e| in the ITAE (1/rad)
S_BOUND_P, S_BOUND_Y = 12, 13  # divergence bounds on |e| (rad)
S_CHECK = 14  # samples between divergence checks
S_K_DIST = 15  # first sample of the input disturbance
S_D_P, S_D_Y = 16, 17  # input disturbance (V)
S_Q_P, S_Q_Y = 18, 19  # encoder resolutions (rad per count), 0 for exact angles
S_W_DU = 20  # weight of the control variation (s/V)
S_PUSH_P, S_PUSH_Y = 21, 22  # torque pushes on one axis each, as volts of its own motor (V)
S_K_PUSH_P0, S_K_PUSH_P1 = 23, 24  # samples [k0, k1) of the pitch push
S_K_PUSH_Y0, S_K_PUSH_Y1 = 25, 26  # samples [k0, k1) of the yaw push
N_SCEN = 27
"""Length of the ``scen`` array."""

DIVERGED = 1.0e9
"""Scale of the fitness of a diverged candidate; larger than any surviving ITAE."""

# Rows of the constants array (one column per candidate).
_KP_P, _KI_P, _KD_P, _KP_Y, _KI_Y, _KD_Y = 0, 1, 2, 3, 4, 5
_G_P, _G_Y = 6, 7  # kp * ki, the integral-voltage gain
_ZLO_P, _ZHI_P, _ZLO_Y, _ZHI_Y = 8, 9, 10, 11  # clamp of z: the integral voltage within limits
_N_CONST = 12

# Rows of the state array.
_TH, _THD, _PS, _PSD = 0, 1, 2, 3  # plant: theta, theta_dot, psi, psi_dot (deviations)
_Z_P, _Z_Y = 4, 5  # integrals of the errors (rad s)
_E0_P, _E0_Y = 6, 7  # previous errors (rad)
_D_P, _D_Y = 8, 9  # (filtered) error derivatives (rad/s)
_ACC = 10  # sum of t_k (w_p |e_p| + w_y |e_y|), true errors
_U0_P, _U0_Y = 11, 12  # previous outputs (V)
_DU = 13  # sum of |u_p[k] - u_p[k-1]| + |u_y[k] - u_y[k-1]|
_N_STATE_ROWS = 14

LANES = 32
"""Candidates simulated side by side in one chunk.

The state of a chunk is an array (rows, LANES) with a row stride fixed at compile time: LLVM then
sees that the rows cannot overlap and vectorises across candidates without run-time alias checks
(with a run-time stride it gives up: too many checks for fourteen rows).
"""
_VECTOR = 4  # float64 lanes of an AVX2 vector: the lanes run are rounded up to a multiple


@njit
def diverged_fitness(k: int, n_steps: int) -> float:
    """Fitness of a candidate found diverged after ``k`` of ``n_steps`` samples."""
    return DIVERGED * (2.0 - k / n_steps)


@njit
def _fill_chunk(
    gains: np.ndarray, first: int, count: int, scen: np.ndarray, c: np.ndarray, s: np.ndarray
) -> None:
    # Constants of candidates first .. first + count - 1 into lanes 0 .. count - 1; every other
    # lane gets zero gains, which keep it at rest (finite and cheap) while it pads the vectors.
    c[:, :] = 0.0
    s[:, :] = 0.0
    for j in range(count):
        i = first + j
        for r in range(6):
            c[r, j] = gains[i, r]
        for axis in range(2):
            g = gains[i, 3 * axis] * gains[i, 3 * axis + 1]
            c[_G_P + axis, j] = g
            if g != 0.0:
                # The same bounds as pid_step: kp ki z within [u_min, u_max].
                lo = scen[S_LO_P + 2 * axis] / g
                hi = scen[S_HI_P + 2 * axis] / g
                if g < 0.0:
                    lo, hi = hi, lo
                c[_ZLO_P + 2 * axis, j] = lo
                c[_ZHI_P + 2 * axis, j] = hi
            # else: no integral action, pid_step freezes z at its initial 0; the clamp to
            # [0, 0] left in place does the same.


@njit
def _clear_lane(c: np.ndarray, s: np.ndarray, j: int) -> None:
    for r in range(c.shape[0]):
        c[r, j] = 0.0
    for r in range(s.shape[0]):
        s[r, j] = 0.0


@njit
def _move_lane(c: np.ndarray, s: np.ndarray, src: int, dst: int) -> None:
    for r in range(c.shape[0]):
        c[r, dst] = c[r, src]
    for r in range(s.shape[0]):
        s[r, dst] = s[r, src]


@njit
def _disturbance_increments(
    plant: np.ndarray, scen: np.ndarray, k: int, k_dist: int
) -> tuple[float, float, float, float]:
    # What the disturbances add to theta, theta_dot, psi, psi_dot over sample k (the same for
    # every candidate): the load step d on both motor voltages goes through the whole input
    # matrix; a push is a torque on one axis only, so it goes through that axis' own column.
    d_p = scen[S_D_P] if k >= k_dist else 0.0
    d_y = scen[S_D_Y] if k >= k_dist else 0.0
    t_p = scen[S_PUSH_P] if scen[S_K_PUSH_P0] <= k < scen[S_K_PUSH_P1] else 0.0
    t_y = scen[S_PUSH_Y] if scen[S_K_PUSH_Y0] <= k < scen[S_K_PUSH_Y1] else 0.0
    return (
        plant[2] * (d_p + t_p) + plant[3] * d_y,
        plant[4] * (d_p + t_p) + plant[5] * d_y,
        plant[8] * d_p + plant[9] * (d_y + t_y),
        plant[10] * d_p + plant[11] * (d_y + t_y),
    )


def _make_itae_kernel(filtered: bool, quantised: bool) -> Callable[..., None]:
    # `filtered` and `quantised` are compile-time constants of each kernel: the loop without
    # derivative filter carries no filter code at all (a run-time branch in it stops LLVM
    # vectorising), and the quantised loop drops the `keep * theta` term, which is then 0.
    @njit
    def kernel(
        gains: np.ndarray, plant: np.ndarray, scen: np.ndarray, noise: np.ndarray, out: np.ndarray
    ) -> None:
        n = gains.shape[0]
        c = np.empty((_N_CONST, LANES))
        s = np.empty((_N_STATE_ROWS, LANES))
        slot = np.empty(LANES, dtype=np.int64)
        a01p = plant[0]
        a11p = plant[1]
        g11 = plant[2]
        g12 = plant[3]
        b11 = plant[4]
        b12 = plant[5]
        a01y = plant[6]
        a11y = plant[7]
        g21 = plant[8]
        g22 = plant[9]
        b21 = plant[10]
        b22 = plant[11]
        ts = scen[S_TS]
        n_steps = int(scen[S_N])
        r_p = scen[S_REF_P]
        r_y = scen[S_REF_Y]
        lo_p = scen[S_LO_P]
        hi_p = scen[S_HI_P]
        lo_y = scen[S_LO_Y]
        hi_y = scen[S_HI_Y]
        tf_p = scen[S_TF_P]
        tf_y = scen[S_TF_Y]
        filt_p = tf_p > 0.0
        filt_y = tf_y > 0.0
        # pid_step's derivative constants (no division per sample): c = 1 / (tf + T), a = tf c.
        c_p = 1.0 / (tf_p + ts)
        c_y = 1.0 / (tf_y + ts)
        a_p = tf_p * c_p
        a_y = tf_y * c_y
        w_p = scen[S_W_P]
        w_y = scen[S_W_Y]
        bound_p = scen[S_BOUND_P]
        bound_y = scen[S_BOUND_Y]
        check_every = max(int(scen[S_CHECK]), 1)
        k_dist = int(scen[S_K_DIST])
        # Encoder reading q floor(theta / q) without a branch: with q = 0 the quantised part is
        # 0 and `keep` 1, so the reading is theta to the last bit.
        q_p = scen[S_Q_P]
        q_y = scen[S_Q_Y]
        iq_p = 1.0 / q_p if q_p > 0.0 else 0.0
        iq_y = 1.0 / q_y if q_y > 0.0 else 0.0
        keep_p = 0.0 if q_p > 0.0 else 1.0
        keep_y = 0.0 if q_y > 0.0 else 1.0
        w_du = scen[S_W_DU]
        for first in range(0, n, LANES):
            n_alive = min(LANES, n - first)
            _fill_chunk(gains, first, n_alive, scen, c, s)
            for j in range(n_alive):
                slot[j] = first + j
            k = 0
            while k < n_steps and n_alive > 0:
                k_end = min(k + check_every, n_steps)
                # Lanes beyond n_alive are at rest; whole vectors avoid a scalar tail loop.
                m = min(LANES, (n_alive + _VECTOR - 1) // _VECTOR * _VECTOR)
                for kk in range(k, k_end):
                    tk = kk * ts
                    twp = tk * w_p
                    twy = tk * w_y
                    ith, ithd, ips, ipsd = _disturbance_increments(plant, scen, kk, k_dist)
                    n_p = noise[kk, 0]
                    n_y = noise[kk, 1]
                    for i in range(m):
                        th = s[_TH, i]
                        thd = s[_THD, i]
                        ps = s[_PS, i]
                        psd = s[_PSD, i]
                        zp = s[_Z_P, i]
                        zy = s[_Z_Y, i]
                        kp_p = c[_KP_P, i]
                        kp_y = c[_KP_Y, i]
                        # Measured errors (eq. 7) and derivatives, as pid_step computes them.
                        if quantised:
                            ep = r_p - (q_p * np.floor(th * iq_p) + n_p)
                            ey = r_y - (q_y * np.floor(ps * iq_y) + n_y)
                        else:
                            ep = r_p - ((q_p * np.floor(th * iq_p) + keep_p * th) + n_p)
                            ey = r_y - ((q_y * np.floor(ps * iq_y) + keep_y * ps) + n_y)
                        diff_p = ep - s[_E0_P, i]
                        diff_y = ey - s[_E0_Y, i]
                        dp = diff_p * c_p
                        dy = diff_y * c_y
                        if filtered:
                            fp = a_p * s[_D_P, i] + c_p * diff_p
                            fy = a_y * s[_D_Y, i] + c_y * diff_y
                            dp = fp if filt_p else dp
                            dy = fy if filt_y else dy
                            s[_D_P, i] = dp
                            s[_D_Y, i] = dy
                        # Eq. 6 and the output limits.
                        vp = kp_p * (ep + c[_KI_P, i] * zp + c[_KD_P, i] * dp)
                        vy = kp_y * (ey + c[_KI_Y, i] * zy + c[_KD_Y, i] * dy)
                        up = lo_p if vp < lo_p else vp
                        up = hi_p if up > hi_p else up
                        uy = lo_y if vy < lo_y else vy
                        uy = hi_y if uy > hi_y else uy
                        # Eq. 8 under conditional integration, then the clamp of the integral
                        # voltage; bitwise & and | (not `and`/`or`) keep the loop branch-free.
                        drp = c[_G_P, i] * ep
                        dry = c[_G_Y, i] * ey
                        wind_p = ((vp > hi_p) & (drp > 0.0)) | ((vp < lo_p) & (drp < 0.0))
                        wind_y = ((vy > hi_y) & (dry > 0.0)) | ((vy < lo_y) & (dry < 0.0))
                        znp = zp + ts * ep
                        znp = c[_ZLO_P, i] if znp < c[_ZLO_P, i] else znp
                        znp = c[_ZHI_P, i] if znp > c[_ZHI_P, i] else znp
                        zny = zy + ts * ey
                        zny = c[_ZLO_Y, i] if zny < c[_ZLO_Y, i] else zny
                        zny = c[_ZHI_Y, i] if zny > c[_ZHI_Y, i] else zny
                        s[_Z_P, i] = zp if wind_p else znp
                        s[_Z_Y, i] = zy if wind_y else zny
                        s[_E0_P, i] = ep
                        s[_E0_Y, i] = ey
                        s[_DU, i] += abs(up - s[_U0_P, i]) + abs(uy - s[_U0_Y, i])
                        s[_U0_P, i] = up
                        s[_U0_Y, i] = uy
                        # The plant over the sample (zero-order hold), disturbances added.
                        s[_TH, i] = th + a01p * thd + g11 * up + g12 * uy + ith
                        s[_THD, i] = a11p * thd + b11 * up + b12 * uy + ithd
                        s[_PS, i] = ps + a01y * psd + g21 * up + g22 * uy + ips
                        s[_PSD, i] = a11y * psd + b21 * up + b22 * uy + ipsd
                        s[_ACC, i] += twp * abs(r_p - th) + twy * abs(r_y - ps)
                k = k_end
                # np.int64, not 0: numba types the call of _move_lane below with j's first type
                # too, and would compile it a second time for Literal[int](0).
                j = np.int64(0)  # type: ignore[assignment]
                while j < n_alive:
                    ep = abs(r_p - s[_TH, j])
                    ey = abs(r_y - s[_PS, j])
                    if ep <= bound_p and ey <= bound_y:
                        j += 1
                        continue
                    # Diverged or not finite: charge it, move the last live lane into its place
                    # and leave the freed lane at rest.
                    out[slot[j]] = diverged_fitness(k, n_steps)
                    n_alive -= 1
                    if j != n_alive:
                        _move_lane(c, s, n_alive, j)
                        slot[j] = slot[n_alive]
                    _clear_lane(c, s, n_alive)
            for j in range(n_alive):
                out[slot[j]] = s[_ACC, j] * ts + w_du * (s[_DU, j] * ts)

    return kernel


_itae_plain = _make_itae_kernel(False, False)
_itae_filtered = _make_itae_kernel(True, False)
_itae_plain_q = _make_itae_kernel(False, True)
_itae_filtered_q = _make_itae_kernel(True, True)


@njit
def itae_batch_kernel(
    gains: np.ndarray, plant: np.ndarray, scen: np.ndarray, noise: np.ndarray, out: np.ndarray
) -> None:
    """Fitness (ITAE plus control variation) of a population of gain sets, into ``out`` (P,).

    Parameters
    ----------
    gains : ndarray, shape (P, 6)
        Rows ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` (ideal form, eq. 6), finite.
    plant : ndarray, shape (12,)
        Discrete model coefficients (module docstring).
    scen : ndarray, shape (N_SCEN,)
        The scenario (``S_*`` indices): from a settled hover at zero (a primed PID with
        e(-1) = 0, so the steps give eq. 6's derivative kick), the references step at sample 0.
    noise : ndarray, shape (n_steps, 2)
        Measurement noise of pitch and yaw at each sample (rad), shared by all candidates.
    out : ndarray, shape (P,)
        ``sum_k t_k (w_p |e_p[k]| + w_y |e_y[k]|) ts + w_du ts sum_k |du[k]|`` with
        ``t_k = k ts`` and the true errors, or the diverged fitness (module docstring).
    """
    quantised = scen[S_Q_P] > 0.0 and scen[S_Q_Y] > 0.0
    if scen[S_TF_P] > 0.0 or scen[S_TF_Y] > 0.0:
        if quantised:
            _itae_filtered_q(gains, plant, scen, noise, out)
        else:
            _itae_filtered(gains, plant, scen, noise, out)
    elif quantised:
        _itae_plain_q(gains, plant, scen, noise, out)
    else:
        _itae_plain(gains, plant, scen, noise, out)


@njit
def simulate_kernel(
    gains: np.ndarray,
    plant: np.ndarray,
    scen: np.ndarray,
    noise: np.ndarray,
    ref: np.ndarray,
    states: np.ndarray,
    voltages: np.ndarray,
) -> float:
    """Simulate one gain set with :func:`pid_step` and return the fitness of the run.

    Parameters
    ----------
    gains : ndarray, shape (6,)
        ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``.
    plant, scen, noise
        As for :func:`itae_batch_kernel`; the references of ``scen`` are not used; ``noise``
        has at least ``n`` rows.
    ref : ndarray, shape (n, 2)
        Pitch and yaw references (rad) at each sample; the loop was settled at zero before
        sample 0 (primed PID with e(-1) = 0).
    states : ndarray, shape (n, 4)
        Output: ``[theta, psi, theta_dot, psi_dot]`` at each sample, before its voltages act.
    voltages : ndarray, shape (n, 2)
        Output: ``[V_p, V_y]`` of the PID (deviation from the trim) over each sample.

    Returns
    -------
    float
        ``sum_k t_k (w_p |e_p[k]| + w_y |e_y[k]|) ts + w_du ts sum_k |du[k]|``, the quantity
        of the batch kernel (not subject to a divergence check).
    """
    n = ref.shape[0]
    ts = scen[S_TS]
    q_p = scen[S_Q_P]
    q_y = scen[S_Q_Y]
    iq_p = 1.0 / q_p if q_p > 0.0 else 0.0  # the batch kernel's expressions, bit for bit
    iq_y = 1.0 / q_y if q_y > 0.0 else 0.0
    keep_p = 0.0 if q_p > 0.0 else 1.0
    keep_y = 0.0 if q_y > 0.0 else 1.0
    k_dist = int(scen[S_K_DIST])
    pid_p = np.zeros(N_STATE)
    pid_y = np.zeros(N_STATE)
    for st in (pid_p, pid_y):
        st[Z] = 0.0
        st[E_PREV] = 0.0
        st[D_FILT] = 0.0
        st[U_LAST] = 0.0
        st[PRIMED] = 1.0
    th = 0.0
    thd = 0.0
    ps = 0.0
    psd = 0.0
    acc = 0.0
    du = 0.0
    u0p = 0.0
    u0y = 0.0
    for k in range(n):
        states[k, 0] = th
        states[k, 1] = ps
        states[k, 2] = thd
        states[k, 3] = psd
        # What the encoders give (module docstring), then the measured errors.
        meas_p = (q_p * np.floor(th * iq_p) + keep_p * th) + noise[k, 0]
        meas_y = (q_y * np.floor(ps * iq_y) + keep_y * ps) + noise[k, 1]
        ep = ref[k, 0] - meas_p
        ey = ref[k, 1] - meas_y
        up = pid_step(
            pid_p, gains[0], gains[1], gains[2], ep, ts, scen[S_LO_P], scen[S_HI_P],
            scen[S_TF_P], 0.0,
        )  # fmt: skip
        uy = pid_step(
            pid_y, gains[3], gains[4], gains[5], ey, ts, scen[S_LO_Y], scen[S_HI_Y],
            scen[S_TF_Y], 0.0,
        )  # fmt: skip
        voltages[k, 0] = up
        voltages[k, 1] = uy
        du += abs(up - u0p) + abs(uy - u0y)
        u0p = up
        u0y = uy
        ith, ithd, ips, ipsd = _disturbance_increments(plant, scen, k, k_dist)
        th_new = th + plant[0] * thd + plant[2] * up + plant[3] * uy + ith
        thd = plant[1] * thd + plant[4] * up + plant[5] * uy + ithd
        ps_new = ps + plant[6] * psd + plant[8] * up + plant[9] * uy + ips
        psd = plant[7] * psd + plant[10] * up + plant[11] * uy + ipsd
        th = th_new
        ps = ps_new
        tk = k * ts
        acc += (tk * scen[S_W_P]) * abs(ref[k, 0] - states[k, 0]) + (tk * scen[S_W_Y]) * abs(
            ref[k, 1] - states[k, 1]
        )
    return acc * ts + scen[S_W_DU] * (du * ts)


__all__ = [
    "DIVERGED",
    "LANES",
    "N_PLANT",
    "N_SCEN",
    "diverged_fitness",
    "itae_batch_kernel",
    "simulate_kernel",
]
