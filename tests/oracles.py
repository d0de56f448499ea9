"""Slow, obvious, plain-Python versions of every numba kernel, for the tests to compare against.

Each oracle follows the documented equations line by line, with no vectorisation and no numba.
"""

from __future__ import annotations

import math

# --- evoctl.models._kernels -------------------------------------------------------------------


def zoh_discretize_oracle(models, ts):
    """Ad (P, 4, 4), Bd (P, 4, 2) of each model row by the definition of the zero-order hold.

    Per axis ``q'' = -a q' + k u``: ``expm([[0, 1, 0], [0, -a, 1], [0, 0, 0]] ts)`` holds the
    axis block of Ad and, in its last column, Bd for a unit gain (one axis at a time, because
    scipy's expm is accurate relative to the norm of its argument, not to each entry).
    """
    import numpy as np
    from scipy.linalg import expm

    ads, bds = [], []
    for k11, k12, k21, k22, a_p, a_y in models:
        ad = np.zeros((4, 4))
        bd = np.zeros((4, 2))
        for angle, rate, a, gains in ((0, 2, a_p, (k11, k12)), (1, 3, a_y, (k21, k22))):
            e = expm(np.array([[0.0, 1.0, 0.0], [0.0, -a, 1.0], [0.0, 0.0, 0.0]]) * ts)
            ad[angle, angle], ad[angle, rate] = e[0, 0], e[0, 1]
            ad[rate, angle], ad[rate, rate] = e[1, 0], e[1, 1]
            for j, k in enumerate(gains):
                bd[angle, j] = e[0, 2] * k
                bd[rate, j] = e[1, 2] * k
        ads.append(ad)
        bds.append(bd)
    return np.array(ads).reshape(-1, 4, 4), np.array(bds).reshape(-1, 4, 2)


def step_angles_oracle(model, t, input_index, amplitude):
    """Angles (n, 2) after a voltage step from rest: the zero-order hold over each time t[i]."""
    import numpy as np

    out = np.zeros((len(t), 2))
    for i, ti in enumerate(t):
        _, bd = zoh_discretize_oracle([model], ti)
        out[i, 0] = bd[0, 0, input_index] * amplitude
        out[i, 1] = bd[0, 1, input_index] * amplitude
    return out


# --- evoctl.control._lqr_kernels --------------------------------------------------------------


def lqri_step_oracle(k, ts, ff, lo, hi, vmax, tr, v, u_last, reference, measurement):
    """One sample of Quanser's FF + LQR + I law (docs/baseline.md), as lists of floats.

    ``v`` (integrators) and ``u_last`` (held output) are lists of two floats, updated in place;
    returns ``[V_p, V_y]``. A non-finite reference, reading or output holds ``u_last``.
    """
    import math

    r_p, r_y = float(reference[0]), float(reference[1])
    th, ps, thd, psd = (float(measurement[i]) for i in range(4))
    if not all(math.isfinite(x) for x in (r_p, r_y, th, ps, thd, psd)):
        return list(u_last)
    e_p = r_p - th
    e_y = r_y - ps
    x = (e_p, e_y, -thd, -psd)
    u = [k[i][0] * x[0] + k[i][1] * x[1] + k[i][2] * x[2] + k[i][3] * x[3] + v[i] for i in (0, 1)]
    u[0] += ff * math.cos(r_p)
    if not all(math.isfinite(x) for x in u):
        return list(u_last)
    u_sat = [min(max(u[i], lo[i]), hi[i]) for i in (0, 1)]
    for i in (0, 1):
        dv = k[i][4] * e_p + k[i][5] * e_y + (u_sat[i] - u[i]) / tr
        v[i] = min(max(v[i] + ts * dv, -vmax), vmax)
    u_last[:] = u_sat
    return list(u_sat)


# --- evoctl.control._kernels ------------------------------------------------------------------


def pid_step_oracle(state, kp, ki, kd, e, T, u_min, u_max, tf, u_ff):
    """One sample of eq. 6-8 with limits, conditional integration and a derivative filter.

    ``state`` is the list-like [z, e_prev, d_filt, u_last, primed] of the kernel, updated in place.
    A non-finite e or u_ff, a non-finite derivative or a NaN output holds u_last and only clears
    ``primed``.
    """
    import math

    z, e_prev, d_prev, u_last, primed = (float(v) for v in state[:5])
    if not (math.isfinite(e) and math.isfinite(u_ff)):
        state[4] = 0.0
        return u_last
    diff = e - e_prev if primed != 0.0 else 0.0
    c = 1.0 / (tf + T)  # the kernel's rounding: products with 1 / (tf + T), no division
    d = (tf * c) * d_prev + c * diff if tf > 0.0 else diff * c
    v = kp * (e + ki * z + kd * d) + u_ff  # eq. 6
    if math.isnan(v) or not math.isfinite(d):
        state[4] = 0.0
        return u_last
    u = min(max(v, u_min), u_max)
    g = kp * ki
    z_new = z
    if g != 0.0:
        pushing_up = v > u_max and g * e > 0.0
        pushing_down = v < u_min and g * e < 0.0
        if not (pushing_up or pushing_down):
            z_new = z + T * e  # eq. 8
            lo, hi = sorted((u_min / g, u_max / g))
            z_new = min(max(z_new, lo), hi)
            if not math.isfinite(z_new):
                z_new = z
    state[0], state[1], state[2], state[3], state[4] = z_new, e, d, u, 1.0
    return u


def pid_retune_oracle(state, old, new, e, T, u_min, u_max, tf, u_ff):
    """Set state[0] (z) so that the new gains' output at error e equals the old gains' output.

    ``old`` and ``new`` are (kp, ki, kd). Returns False (nothing changed) on a faulty sample.
    """
    import math

    if not (math.isfinite(e) and math.isfinite(u_ff)):
        return False
    z, e_prev, d_prev, _, primed = (float(v) for v in state[:5])
    diff = e - e_prev if primed != 0.0 else 0.0
    c = 1.0 / (tf + T)  # the kernel's rounding: products with 1 / (tf + T), no division
    d = (tf * c) * d_prev + c * diff if tf > 0.0 else diff * c
    kp0, ki0, kd0 = old
    kp1, ki1, kd1 = new
    v_old = kp0 * (e + ki0 * z + kd0 * d) + u_ff
    if math.isnan(v_old) or not math.isfinite(d):
        return False
    u_old = min(max(v_old, u_min), u_max)
    g = kp1 * ki1
    if g == 0.0:
        return True
    z_new = (u_old - u_ff - kp1 * (e + kd1 * d)) / g
    lo, hi = sorted((u_min / g, u_max / g))
    z_new = min(max(z_new, lo), hi)
    if math.isfinite(z_new):
        state[0] = z_new
    return True


# --- evoctl.ga._kernels -----------------------------------------------------------------------
# The GA oracles take the same uniforms as the kernels (layout in the _kernels docstring).


def ga_reflect_oracle(x, low, high):
    """Mirror x at whichever bound it is beyond, again and again, until it is inside."""
    while x < low or x > high:
        x = 2.0 * low - x if x < low else 2.0 * high - x
    return x


def ga_tournament_oracle(fitness, u):
    """Binary tournaments: contestants int(u * P); the first wins ties."""
    n = len(fitness)
    winners = []
    for u0, u1 in u:
        i, j = min(int(u0 * n), n - 1), min(int(u1 * n), n - 1)
        winners.append(i if fitness[i] <= fitness[j] else j)
    return winners


def ga_blend_pair_oracle(a, b, low, high, alpha, u):
    """BLX-alpha children of genes a, b: gamma on [-alpha, 1 + alpha], then reflection."""
    gamma = -alpha + u * (1.0 + 2.0 * alpha)
    child_a = (1.0 - gamma) * a + gamma * b
    child_b = gamma * a + (1.0 - gamma) * b
    return ga_reflect_oracle(child_a, low, high), ga_reflect_oracle(child_b, low, high)


def ga_mutate_oracle(x, low, high, rate, u):
    """Uniform mutation of one gene: redrawn as low + (u / rate)(high - low) when u < rate."""
    return min(low + (u / rate) * (high - low), high) if u < rate else x


def ga_polynomial_oracle(x, low, high, eta, v):
    """Deb's polynomial bounded mutation at uniform v (as DEAP's mutPolynomialBounded)."""
    d1, d2 = (x - low) / (high - low), (high - x) / (high - low)
    if v < 0.5:
        val = 2.0 * v + (1.0 - 2.0 * v) * (1.0 - d1) ** (eta + 1.0)
        dq = val ** (1.0 / (eta + 1.0)) - 1.0
    else:
        val = 2.0 * (1.0 - v) + 2.0 * (v - 0.5) * (1.0 - d2) ** (eta + 1.0)
        dq = 1.0 - val ** (1.0 / (eta + 1.0))
    return min(max(x + dq * (high - low), low), high)


def ga_perturb_pair_oracle(a, b, low, high, n_genes, eta, v):
    """Genes of a pair not crossed: opposite polynomial steps with probability 1 / n_genes."""
    if v * n_genes >= 1.0:
        return a, b
    w = v * n_genes
    return ga_polynomial_oracle(a, low, high, eta, w), ga_polynomial_oracle(
        b, low, high, eta, 1 - w
    )


def ga_elite_oracle(fitness, n_elite):
    """The n_elite lowest fitness values, best first, lower index first among ties."""
    return sorted(range(len(fitness)), key=lambda i: (fitness[i], i))[:n_elite]


def ga_generation_step_oracle(population, fitness, bounds, n_elite, pc, pm, alpha, u, eta=100.0):
    """One generation: elite, then pairs of tournament winners, BLX-alpha (or, a pair not
    crossed, the polynomial perturbation), uniform mutation.

    Returns (new population as a list of rows, new fitness list with NaN for offspring).
    """
    n, n_genes = len(population), len(bounds)
    new_pop, new_fit = [], []
    for i in ga_elite_oracle(fitness, n_elite):
        new_pop.append([float(v) for v in population[i]])
        new_fit.append(float(fitness[i]))
    stride = 5 + 3 * n_genes
    p = 0
    while len(new_pop) < n:
        w = u[p * stride : (p + 1) * stride]
        ia, ib = ga_tournament_oracle(fitness, [(w[0], w[1]), (w[2], w[3])])
        children = [[float(v) for v in population[ia]], [float(v) for v in population[ib]]]
        for g in range(n_genes):
            low, high = bounds[g]
            if w[4] < pc:
                children[0][g], children[1][g] = ga_blend_pair_oracle(
                    children[0][g], children[1][g], low, high, alpha, w[5 + g]
                )
            elif pm > 0.0:
                children[0][g], children[1][g] = ga_perturb_pair_oracle(
                    children[0][g], children[1][g], low, high, n_genes, eta, w[5 + g]
                )
        for c in range(2):
            for g in range(n_genes):
                low, high = bounds[g]
                children[c][g] = ga_mutate_oracle(
                    children[c][g], low, high, pm, w[5 + (1 + c) * n_genes + g]
                )
        for child in children:
            if len(new_pop) < n:
                new_pop.append(child)
                new_fit.append(float("nan"))
        p += 1
    return new_pop, new_fit


def ga_store_fitness_oracle(fitness, start, values):
    """fitness[start:] = values with NaN as +inf; returns (fitness, best index, best, mean).

    The mean is over the finite entries (NaN if none).
    """
    import math

    f = [float(v) for v in fitness]
    for i, v in enumerate(values):
        f[start + i] = math.inf if math.isnan(v) else float(v)
    best = min(range(len(f)), key=lambda i: (f[i], i))
    finite = [v for v in f if math.isfinite(v)]
    mean = sum(finite) / len(finite) if finite else math.nan
    return f, best, f[best], mean


def ga_first_outside_oracle(x, bounds):
    """Row-major index of the first gene that is not finite or outside its bounds, else -1."""
    import math

    for i, row in enumerate(x):
        for g, v in enumerate(row):
            low, high = bounds[g]
            if not math.isfinite(v) or v < low or v > high:
                return i * len(bounds) + g
    return -1


# --- evoctl.plants._kernels -------------------------------------------------------------------


def heli_rhs_oracle(x, u, params, tau=(0.0, 0.0)):
    """[theta', psi', theta'', psi''] of docs/plant.md's equations of motion, term by term."""
    import math

    theta, _psi, theta_dot, psi_dot = (float(v) for v in x)
    v_p, v_y = (float(v) for v in u)
    tau_p, tau_y = (float(v) for v in tau)
    P = params
    m, arm, g = P.m_heli, P.l_cm, P.g
    j_tp = P.J_eq_p + m * arm**2
    j_ty = P.J_eq_y + m * arm**2 * math.cos(theta) ** 2
    pitch_torque = (
        P.K_pp * v_p
        + P.K_py * v_y
        - P.B_p * theta_dot
        - m * g * arm * math.cos(theta)
        - m * arm**2 * math.sin(theta) * math.cos(theta) * psi_dot**2
        + tau_p
    )
    yaw_torque = (
        P.K_yp * v_p
        + P.K_yy * v_y
        - P.B_y * psi_dot
        + 2.0 * m * arm**2 * math.sin(theta) * math.cos(theta) * theta_dot * psi_dot
        + tau_y
    )
    return [theta_dot, psi_dot, pitch_torque / j_tp, yaw_torque / j_ty]


def heli_simulate_oracle(
    params_list, p_index, t, u, tau, dt, lag_tau, x0, theta_min, theta_max, v_max
):
    """Plain-Python replay: the documented hold, amplifier, stops and RK4 of the simulator.

    Returns (states (n, 4) at t[k] before u[k] acts, applied voltages (n, 2), #non-finite).
    Each interval t[k] -> t[k+1] is cut into ceil(h / dt) equal RK4 steps on the state
    [theta, psi, theta', psi', vm_p, vm_y] (vm: motor voltages, lagged when lag_tau > 0). In a
    stage at a stop with the rate into it, the rate counts as zero and an acceleration into the
    stop as zero; after each step a pitch beyond a stop is put on it, its rate into it zeroed.
    """
    import math

    def rhs(s, vc, params, tq):
        th, _ps, thd, psd, vmp, vmy = s
        if lag_tau > 0.0:
            volts = (vmp, vmy)
            dvm = ((vc[0] - vmp) / lag_tau, (vc[1] - vmy) / lag_tau)
        else:
            volts = vc
            dvm = (0.0, 0.0)
        into_low = th <= theta_min and thd <= 0.0
        into_high = th >= theta_max and thd >= 0.0
        rate = 0.0 if (into_low or into_high) else thd
        _, _, thdd, psdd = heli_rhs_oracle([th, 0.0, rate, psd], volts, params, tq)
        if into_low:
            thdd = max(thdd, 0.0)
        if into_high:
            thdd = min(thdd, 0.0)
        return [rate, psd, thdd, psdd, dvm[0], dvm[1]]

    def amplifier(v, limit):
        if not math.isfinite(v):
            return 0.0, 1
        return min(max(v, -limit), limit), 0

    s = [float(v) for v in x0] + [0.0, 0.0]
    states, applied, bad = [], [], 0
    n = len(t)
    for k in range(n):
        states.append(s[:4])
        vp, bp = amplifier(float(u[k][0]), v_max[0])
        vy, by = amplifier(float(u[k][1]), v_max[1])
        bad += bp + by
        applied.append([vp, vy])
        if k + 1 == n:
            break
        span = float(t[k + 1]) - float(t[k])
        n_sub = max(1, math.ceil(span / dt - 1e-9))
        h = span / n_sub
        params = params_list[p_index[k]]
        tq = (float(tau[k][0]), float(tau[k][1]))
        for _ in range(n_sub):
            k1 = rhs(s, (vp, vy), params, tq)
            k2 = rhs([a + 0.5 * h * b for a, b in zip(s, k1, strict=True)], (vp, vy), params, tq)
            k3 = rhs([a + 0.5 * h * b for a, b in zip(s, k2, strict=True)], (vp, vy), params, tq)
            k4 = rhs([a + h * b for a, b in zip(s, k3, strict=True)], (vp, vy), params, tq)
            s = [
                a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
            ]
            if s[0] <= theta_min:
                s[0], s[2] = theta_min, max(s[2], 0.0)
            elif s[0] >= theta_max:
                s[0], s[2] = theta_max, min(s[2], 0.0)
        if lag_tau <= 0.0:
            s[4], s[5] = vp, vy
    return states, applied, bad


def encoder_oracle(angle, ref, counts_per_rev):
    """Whole encoder counts from ref: ref + res floor((angle - ref) / res), res = 2 pi / counts."""
    import math

    res = 2.0 * math.pi / counts_per_rev
    return ref + res * math.floor((angle - ref) / res)


def velocity_filter_oracle(x, b, a):
    """Direct form I difference equation of H(z) = b(z^-1) / a(z^-1) from rest, x given in order."""
    y = []
    x1 = x2 = y1 = y2 = 0.0
    for xn in x:
        yn = (b[0] * xn + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2) / a[0]
        y.append(yn)
        x2, x1 = x1, xn
        y2, y1 = y1, yn
    return y


# --- evoctl.ident._kernels --------------------------------------------------------------------


def ident_zoh_oracle(a, ts):
    """(phi12, phi22, gam1, gam2) of ``1 / (s (s + a))``, state [angle, rate], by Van Loan."""
    import numpy as np
    from scipy.linalg import expm

    e = expm(np.array([[0.0, 1.0, 0.0], [0.0, -a, 1.0], [0.0, 0.0, 0.0]]) * ts)
    return e[0, 1], e[1, 1], e[0, 2], e[1, 2]


def ident_simulate_oracle(a, ts, u, x0=(0.0, 0.0)):
    """Angle of ``1 / (s (s + a))`` driven by ``u`` from state ``x0``: y[k] before u[k] acts."""
    phi12, phi22, gam1, gam2 = ident_zoh_oracle(a, ts)
    x1, x2 = x0
    out = []
    for uk in u:
        out.append(x1)
        x1, x2 = x1 + phi12 * x2 + gam1 * uk, phi22 * x2 + gam2 * uk
    return out


def ident_sosfilt_oracle(sos, x):
    """Cascade of biquads ``y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x`` from rest,
    by the difference equation (direct form I), one section after the other."""
    y = [float(v) for v in x]
    for b0, b1, b2, _, a1, a2 in sos:
        xin = y
        y = []
        for k in range(len(xin)):
            acc = b0 * xin[k]
            if k >= 1:
                acc += b1 * xin[k - 1] - a1 * y[k - 1]
            if k >= 2:
                acc += b2 * xin[k - 2] - a2 * y[k - 2]
            y.append(acc)
    return y


def ident_segment_rows_oracle(sos, n, segments, max_rows=24):
    """The raw nuisance rows of excluded segments, filtered: hats on knots c samples apart
    (c = ceil(length / max_rows)) over each segment, then the unit step after it."""
    import numpy as np
    import scipy.signal

    rows = []
    for k0, k1 in segments:
        c = -(-(k1 - k0 + 1) // max_rows)
        knots = list(range(k0, k1 + 1, c))
        if knots[-1] != k1:
            knots.append(k1)
        for knot in knots:
            t = np.arange(n)
            hat = np.clip(1.0 - np.abs(t - knot) / c, 0.0, None)
            hat[(t < k0) | (t > k1)] = 0.0
            rows.append(hat)
        if k1 + 1 < n:
            rows.append((np.arange(n) > k1).astype(float))
    return scipy.signal.sosfilt(sos, np.array(rows), axis=1)


def ident_dot_oracle(a, b):
    """``_dot``: four partial sums over the samples ``k = i (mod 4)`` below the last multiple
    of four, each in increasing ``k``, the rest added to the first; then ``(s0 + s1) + (s2 + s3)``.
    """
    n = len(a)
    m = n - n % 4
    s = [0.0, 0.0, 0.0, 0.0]
    for k in range(m):
        s[k % 4] += float(a[k]) * float(b[k])
    for k in range(m, n):
        s[0] += float(a[k]) * float(b[k])
    return (s[0] + s[1]) + (s[2] + s[3])


def ident_orthogonalise_twice_oracle(q, p, x):
    """Classical Gram-Schmidt of ``x`` against the rows ``q[:p]``, twice: in each pass every
    inner product from the same ``x`` (``ident_dot_oracle``), then ``x += -d_j q_j`` for one row
    after the other (numpy's elementwise product and sum: one rounding each, as in the kernel).
    Returns the new ``x``."""
    import numpy as np

    x = np.array(x, dtype=np.float64)
    for _ in range(2):
        d = [ident_dot_oracle(q[j], x) for j in range(p)]
        for j in range(p):
            x = x + (-d[j]) * q[j]
    return x


def ident_segment_basis_oracle(sos, n, q0, segments, max_rows=24):
    """``_segment_basis``: ``q0``'s rows, then ``ident_segment_rows_oracle``'s rows, each
    orthogonalised against all rows before it (``ident_orthogonalise_twice_oracle``) and
    scaled to unit norm, or zeroed if its norm fell below 1e-12 of its norm before."""
    import numpy as np

    raw = ident_segment_rows_oracle(sos, n, segments, max_rows)
    q = np.vstack([np.asarray(q0, dtype=np.float64), raw])
    m0 = len(q0)
    for i in range(len(raw)):
        row = q[m0 + i]
        norm0 = math.sqrt(ident_dot_oracle(row, row))
        row = ident_orthogonalise_twice_oracle(q, m0 + i, row)
        norm = math.sqrt(ident_dot_oracle(row, row))
        q[m0 + i] = np.zeros(n) if norm == 0.0 or norm <= 1e-12 * norm0 else row / norm
    return q


def ident_project_out_oracle(q0, q3, x, ratio=1e-4):
    """``_project_out``: classical Gram-Schmidt of ``x`` against the rows of ``q0`` then ``q3``,
    a second pass when the first left less than ``ratio`` of the squared norm. For two rows in
    ``q0`` and one in ``q3`` the update is ``x -= d0 q0 + d1 q1 + d2 q3`` (one expression), else
    ``x += -d_j q_j`` row after row. Returns the new ``x``."""
    import numpy as np

    rows = [np.asarray(r, dtype=np.float64) for r in list(q0) + list(q3)]
    x = np.array(x, dtype=np.float64)
    before = ident_dot_oracle(x, x)
    for _ in range(2):
        d = [ident_dot_oracle(r, x) for r in rows]
        if len(q0) == 2 and len(q3) == 1:
            x = x - (d[0] * rows[0] + d[1] * rows[1] + d[2] * rows[2])
        else:
            for dj, r in zip(d, rows, strict=True):
                x = x + (-dj) * r
        after = ident_dot_oracle(x, x)
        if after >= ratio * before:
            break
        before = after
    return x


def ident_find_transients_oracle(window, e, ratio, *, excluded, worst_only, ratio_limit):
    """``evoctl.ident.robust.find_transients`` with the residual ``e`` and chunk ratios ``ratio``
    given, as first written: numpy's maximum and every chunk's bounds listed."""
    import numpy as np

    from evoctl.ident import robust

    n = e.shape[0]
    size = robust.chunk_size(window.ts)
    n_chunks = n // size
    if n_chunks < 5:
        return []
    if not ratio.max() >= ratio_limit:
        return []
    out_mask = robust.excluded_mask(n, excluded)
    bounds = [(j * size, (j + 1) * size if j < n_chunks - 1 else n) for j in range(n_chunks)]
    order = np.argsort(-ratio)
    lead = round(robust.TRANSIENT_LEAD_S / window.ts)
    segs = []
    taken = [False] * n_chunks
    for j in order:
        if ratio[j] < ratio_limit:
            break
        if taken[j]:
            continue
        lo = hi = j
        edge = max(robust.TRANSIENT_EDGE_RATIO, ratio[j] / ratio_limit)
        while lo > max(0, j - 2) and ratio[lo - 1] > edge and not taken[lo - 1]:
            lo -= 1
        while hi < min(n_chunks - 1, j + 3) and ratio[hi + 1] > edge and not taken[hi + 1]:
            hi += 1
        for i in range(lo, hi + 1):
            taken[i] = True
        segs.append((max(0, bounds[lo][0] - lead), bounds[hi][1] - 1))
        if worst_only:
            break
    segs = robust.merge_segments(segs)
    total = sum(b - a + 1 for a, b in segs) + np.count_nonzero(out_mask)
    if total > robust.MAX_EXCLUDED_FRACTION * n:
        return []
    return [(int(a), int(b)) for a, b in segs]


def ident_criterion_oracle(u, y, ts, sos, model):
    """Eq. 5 with the initial state and trim estimated, from raw data, the obvious way.

    Subtract the first samples; filter inputs and outputs; simulate each output of the model
    from zero state on the filtered inputs; per output, regress the error on the filtered free
    responses (unit initial angle, unit initial rate, unit constant input) by least squares and
    keep the residual; return ``log det`` of the residuals' covariance (det floored at 1e-300).
    """
    import math

    import numpy as np

    k11, k12, k21, k22, a_p, a_y = (float(v) for v in model)
    n = len(u)
    uf = [ident_sosfilt_oracle(sos, [u[k][j] - u[0][j] for k in range(n)]) for j in range(2)]
    yf = [ident_sosfilt_oracle(sos, [y[k][j] - y[0][j] for k in range(n)]) for j in range(2)]
    errors = []
    for ch, (a, ka, kb) in enumerate(((a_p, k11, k12), (a_y, k21, k22))):
        drive = [ka * uf[0][k] + kb * uf[1][k] for k in range(n)]
        pred = ident_simulate_oracle(a, ts, drive)
        e = np.array([yf[ch][k] - pred[k] for k in range(n)])
        basis = [
            ident_simulate_oracle(a, ts, [0.0] * n, x0=(1.0, 0.0)),
            ident_simulate_oracle(a, ts, [0.0] * n, x0=(0.0, 1.0)),
            ident_simulate_oracle(a, ts, [1.0] * n),
        ]
        z = np.column_stack([ident_sosfilt_oracle(sos, b) for b in basis])
        coef, *_ = np.linalg.lstsq(z, e, rcond=None)
        errors.append(e - z @ coef)
    e = np.column_stack(errors)
    det = float(np.linalg.det(e.T @ e / n))
    return math.log(max(det, 1e-300))


def ident_decode_oracle(genes, columns, log, fixed):
    """Models (rows of six) from genes: ``fixed`` with each gene in its column, exp() if log."""
    import math

    out = []
    for row in genes:
        m = [float(v) for v in fixed]
        for g, col in enumerate(columns):
            m[int(col)] = math.exp(row[g]) if log[g] else float(row[g])
        out.append(m)
    return out


# --- evoctl.control._closed_loop_kernels ------------------------------------------------------


def closed_loop_itae_oracle(
    gains,
    model,
    ts,
    n_steps,
    ref,
    limits,
    tf,
    weights,
    bounds,
    check_every,
    k_dist,
    dist,
    quantization=(0.0, 0.0),
    noise=None,
    du_weight=0.0,
    pushes=(),
):
    """Fitness of one gain set (eq. 9 plus control variation) on the linear model, plain loops.

    ``pushes``: ``(axis, volts, k0, k1)`` tuples, a torque on one axis (0 pitch, 1 yaw) over
    samples ``[k0, k1)``, entering through that axis' own column of Bd only.

    From a settled hover at zero (a primed PID with e(-1) = 0) the references step to ``ref`` at
    sample 0; each sample: the encoders read ``q floor(angle / q)`` (exact angles for q = 0)
    plus ``noise[k]``, e = ref - reading (eq. 7), the PID law of ``pid_step_oracle`` per axis
    (limits ``limits`` = [lo_p, hi_p, lo_y, hi_y]), the input disturbance ``dist`` added from
    sample ``k_dist`` on, x <- Ad x + Bd u. Fitness = sum_k k ts (w_p |ep| + w_y |ey|) ts on
    the true errors + du_weight ts sum_k (|du_p| + |du_y|), u[-1] = 0. Every ``check_every``
    samples: an |e| beyond ``bounds`` (or NaN) ends the run with the fitness
    1e9 (2 - k / n_steps), k the samples simulated.
    """
    import math

    ad, bd = zoh_discretize_oracle([list(model)], ts)
    ad, bd = ad[0], bd[0]
    x = [0.0, 0.0, 0.0, 0.0]
    pid = [[0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 1.0]]  # primed, e(-1) = 0
    acc = 0.0
    variation = 0.0
    u_prev = [0.0, 0.0]
    for k in range(n_steps):
        reading = []
        for a in range(2):
            q = quantization[a]
            y = q * math.floor(x[a] / q) if q > 0.0 else x[a]
            reading.append(y + (0.0 if noise is None else noise[k][a]))
        e = [ref[0] - reading[0], ref[1] - reading[1]]
        u = [
            pid_step_oracle(pid[a], *gains[3 * a : 3 * a + 3], e[a], ts, limits[2 * a],
                            limits[2 * a + 1], tf[a], 0.0)
            for a in range(2)
        ]  # fmt: skip
        variation += abs(u[0] - u_prev[0]) + abs(u[1] - u_prev[1])
        u_prev = list(u)
        true_e = [abs(ref[0] - x[0]), abs(ref[1] - x[1])]
        if k >= k_dist:
            u = [u[0] + dist[0], u[1] + dist[1]]
        torque = [0.0, 0.0]
        for axis, volts, k0, k1 in pushes:
            if k0 <= k < k1:
                torque[axis] += volts
        x = [
            sum(ad[i][j] * x[j] for j in range(4))
            + sum(bd[i][j] * u[j] for j in range(2))
            + bd[i][i % 2] * torque[i % 2]
            for i in range(4)
        ]
        acc += k * ts * (weights[0] * true_e[0] + weights[1] * true_e[1])
        done = k + 1
        if done % check_every == 0 or done == n_steps:
            ep, ey = abs(ref[0] - x[0]), abs(ref[1] - x[1])
            if not (ep <= bounds[0] and ey <= bounds[1]) or math.isnan(ep + ey):
                return 1e9 * (2.0 - done / n_steps)
    return acc * ts + du_weight * variation * ts


# --- evoctl.runtime.supervision.rules ---------------------------------------------------------


class SupervisorRulesOracle:
    """The supervisor's per-sample rules, one sample at a time, in plain Python objects.

    ``apply`` returns the :class:`~evoctl.runtime.supervision.rules.Outcome` flags as an int and
    the numbers a decision is worded with, as the compiled ``apply_row`` does; ``outstanding``
    and ``confirmed`` are set by the caller as the other machines would. The rules
    (docs/architecture.md):
    the RMS window over ``metric_window_s`` (a list of samples and running sums of their squares,
    added to and taken from in time order, restarted from the one sample left), a set-point change
    restarting it with a grace time that widens the envelope by the step, the fallback armed inside
    the envelope, engaged beyond it or near the stops (resuming halted loops), released inside a
    fraction of it for ``release_s``; while the PID drives, degraded tracking retunes at a bounded
    rate or resumes, satisfactory tracking halts.
    """

    def __init__(self, config):
        d2r = math.pi / 180.0
        self.c = config
        self.env = (config.envelope_deg[0] * d2r, config.envelope_deg[1] * d2r)
        self.stop = (40.5 - config.stop_margin_deg) * d2r
        self.window = []  # (t, a**2, b**2)
        self.sums = (0.0, 0.0)
        self.t_start = None
        self.refs = None
        self.grace_until = -math.inf
        self.allowance = (0.0, 0.0)
        self.satisfied_since = None
        self.evolving = True
        self.baseline = (0.0, 0.0)
        self.resumed_at = 0.0
        self.last_degraded = None
        self.armed = False
        self.active = False
        self.held = False
        self.inside_since = None
        self.outstanding = False
        self.confirmed = False

    def rms_deg(self):
        if not self.window:
            return (0.0, 0.0)
        n = len(self.window)
        s0, s1 = self.sums
        return (
            math.degrees(math.sqrt(max(s0, 0.0) / n)),
            math.degrees(math.sqrt(max(s1, 0.0) / n)),
        )

    def reset_window(self):
        self.window = []
        self.sums = (0.0, 0.0)
        self.t_start = None

    def halt(self):
        self.baseline = self.rms_deg()
        self.evolving = False
        self.satisfied_since = None

    def resume(self, t):
        self.evolving = True
        self.resumed_at = t

    def engage(self, held):
        self.active, self.held, self.inside_since, self.satisfied_since = True, held, None, None

    def release(self):
        self.active, self.held, self.inside_since = False, False, None
        self.reset_window()

    def apply(self, t, ep, ey, pitch, refs):
        from evoctl.runtime.supervision.rules import Outcome as O

        if not (math.isfinite(ep) and math.isfinite(ey)):
            ep = ey = math.inf
        nums = {"ep": ep, "ey": ey, "pitch": pitch}
        if refs is not None:
            last = self.refs
            if last is not None and (
                abs(refs[0] - last[0]) > 1e-6 or abs(refs[1] - last[1]) > 1e-6
            ):
                self.reset_window()
                self.satisfied_since = None
                self.grace_until = t + self.c.reference_grace_s
                self.allowance = (abs(refs[0] - last[0]), abs(refs[1] - last[1]))
            self.refs = refs
        if math.isfinite(ep):
            if self.t_start is None:
                self.t_start = t
            a2, b2 = ep * ep, ey * ey
            self.window.append((t, a2, b2))
            s0, s1 = self.sums[0] + a2, self.sums[1] + b2
            while self.window and self.window[0][0] <= t - self.c.metric_window_s:
                old = self.window.pop(0)
                s0, s1 = s0 - old[1], s1 - old[2]
            self.sums = (a2, b2) if len(self.window) == 1 else (s0, s1)
        abs_p, abs_y = abs(ep), abs(ey)
        if not self.armed and abs_p <= self.env[0] and abs_y <= self.env[1]:
            self.armed = True
        if self.active:
            f = self.c.release_fraction
            inside = (
                abs_p <= f * self.env[0] and abs_y <= f * self.env[1] and abs(pitch) <= self.stop
            )
            if not inside:
                self.inside_since = None
            elif self.inside_since is None:
                self.inside_since = t
            if self.held or self.inside_since is None or t - self.inside_since < self.c.release_s:
                return 0, nums
            self.release()
            return int(O.RELEASED), nums
        if not self.armed:
            return 0, nums
        allow = self.allowance if t < self.grace_until else (0.0, 0.0)
        lim = (self.env[0] + allow[0], self.env[1] + allow[1])
        nums.update(lim_p=lim[0], lim_y=lim[1])
        why = (O.PITCH_ERROR if abs_p > lim[0] else 0) | (O.YAW_ERROR if abs_y > lim[1] else 0)
        why |= O.NEAR_STOP if abs(pitch) > self.stop else 0
        if why:
            self.engage(False)
            why |= O.ENGAGED | O.RETUNE
            if not self.evolving:
                self.resume(t)
                why |= O.RESUMED
            return int(why), nums
        span = self.c.metric_window_s
        full = self.t_start is not None and t - self.t_start >= span * (1.0 - 1e-9)
        if not full or t < self.grace_until:
            self.satisfied_since = None
            return 0, nums
        rms = self.rms_deg()
        c = self.c
        thr = tuple(
            max(c.retune_error_deg[a], c.retune_factor * self.baseline[a]) for a in range(2)
        )
        nums.update(rms=rms, thr=thr)
        if rms[0] > thr[0] or rms[1] > thr[1]:
            self.satisfied_since = None
            if not self.evolving:
                self.resume(t)
                self.last_degraded = t
                return int(O.RESUMED | O.RETUNE), nums
            last = self.last_degraded
            if self.outstanding or (last is not None and t - last < c.retune_interval_s):
                return 0, nums
            self.last_degraded = t
            return int(O.RETUNE), nums
        sat = c.satisfied_error_deg
        if not (
            self.evolving and rms[0] < sat[0] and rms[1] < sat[1] and self.confirmed
            and not self.outstanding and t - self.resumed_at >= c.min_evolve_s
        ):  # fmt: skip
            self.satisfied_since = None
            return 0, nums
        if self.satisfied_since is None:
            self.satisfied_since = t
        if t - self.satisfied_since < c.hold_s:
            return 0, nums
        self.halt()
        return int(O.HALTED), nums


# --- evoctl.runtime._sample_kernels ----------------------------------------------------------


class SensorGuardOracle:
    """The sensor guard's rules (evoctl.runtime.sensor_guard, module doc) on named fields.

    ``check(meas, u, ref)`` bridges the list ``meas`` in place and returns None or the wording
    of the latched fault, like :meth:`SensorGuard.check`; :meth:`state` lays the fields out as
    the kernel's state array (``_sample_kernels`` module doc) for a comparison.
    """

    def __init__(self, Ts, config):
        import math

        from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, V_P_MAX, V_Y_MAX

        c = self.config = config
        self.limits = (V_P_MAX, V_Y_MAX)
        self.stop_lo = THETA_MIN + math.radians(1.0)
        self.stop_hi = THETA_MAX - math.radians(1.0)
        self.persist = max(2, round(c.persist_time / Ts))
        self.stuck_n = max(2, round(c.stuck_time / Ts))
        self.saturation_n = max(2, round(c.saturation_time / Ts))
        self.stop_n = max(2, round(c.stop_time / Ts))
        self.step = c.max_rate * Ts
        self.drive_gain = 1.0 - math.exp(-Ts / c.stuck_filter_time)
        self.sat_run = [0, 0]
        self.sat_err = [math.nan, math.nan]
        self.top_run = self.low_run = self.samples = 0
        bounds = ((THETA_MIN - c.range_margin, THETA_MAX + c.range_margin),
                  (-c.yaw_limit, c.yaw_limit))  # fmt: skip
        self.ch = [
            {"lo": lo, "hi": hi, "good": None, "rate": 0.0, "held": 0, "bad": 0, "dens": 0,
             "raw": math.nan, "same": 0, "u_min": math.inf, "u_max": -math.inf, "moved": 0,
             "drive": None, "counts": [0, 0, 0, 0]}
            for lo, hi in bounds
        ]  # fmt: skip
        self.latched = None

    def check(self, meas, u, ref=None):
        import math

        if self.latched is not None:
            return self.latched
        c = self.config
        sensors, motors = ("pitch_sensor", "yaw_sensor"), ("pitch_motor", "yaw_motor")
        self.samples += 1
        for i in (0, 1):
            if abs(u[i]) >= self.limits[i] - c.saturation_band:
                self.sat_run[i] += 1
                good = self.ch[i]["good"]
                err = math.nan if ref is None or good is None else abs(ref[i] - good)
                if self.sat_run[i] == 1:
                    self.sat_err[i] = err
                elif self.sat_run[i] >= self.saturation_n:
                    if self.sat_err[i] - err >= c.progress_min or err <= c.progress_min:
                        self.sat_run[i] = 1
                        self.sat_err[i] = err
                    else:
                        e0, e1 = math.degrees(self.sat_err[i]), math.degrees(err)
                        why = (f"saturated (at {u[i]:+.1f} V for {self.sat_run[i]} samples, "
                               f"error {e0:.1f} -> {e1:.1f} deg)")  # fmt: skip
                        return self._latch(motors[i], why)
            else:
                self.sat_run[i] = 0
        for i, ch in enumerate(self.ch):
            x, r = meas[i], meas[i + 2]
            # what accelerates the axis, in volts of its own motor, low-passed
            drive = u[i] + c.stuck_coupling[i] * u[1 - i]
            if ch["drive"] is None:
                ch["drive"] = drive
            else:
                ch["drive"] += self.drive_gain * (drive - ch["drive"])
            if x == ch["raw"]:
                ch["same"] += 1
                ch["u_min"] = min(ch["u_min"], ch["drive"])
                ch["u_max"] = max(ch["u_max"], ch["drive"])
                if ch["u_max"] - ch["u_min"] >= c.stuck_span:
                    ch["moved"] += 1
            else:
                ch["same"] = ch["moved"] = 0
                ch["u_min"], ch["u_max"] = math.inf, -math.inf
            ch["raw"] = x
            rule = None
            if not (math.isfinite(x) and math.isfinite(r)):
                rule = 0
            elif not ch["lo"] <= x <= ch["hi"]:
                rule = 1
            elif ch["good"] is not None and (
                abs(x - ch["good"]) > self.step * (ch["held"] + 1) + c.tolerance
                or abs(r) > c.max_rate
            ):
                rule = 2
            elif ch["moved"] >= self.stuck_n and not (
                i == 0 and not self.stop_lo < x < self.stop_hi
            ):
                ch["counts"][3] += 1
                span = ch["u_max"] - ch["u_min"]
                why = f"stuck (unchanged for {ch['same'] + 1} samples, voltage span {span:.2f} V)"
                return self._latch(sensors[i], why)
            if rule is None:
                ch.update(good=x, rate=r, held=0, bad=0)
                ch["dens"] = max(ch["dens"] - 1, 0)
                continue
            name = ("finite", "range", "rate")[rule]
            ch["counts"][rule] += 1
            ch["bad"] += 1
            ch["dens"] += c.density_gain
            ch["held"] += 1
            if ch["good"] is None:
                return self._latch(sensors[i], f"{name} (before any good sample)")
            if ch["bad"] >= self.persist:
                return self._latch(sensors[i], f"{name} ({ch['bad']} consecutive samples)")
            if ch["dens"] >= c.density_limit:
                why = f"{name} (error density {ch['dens']} >= {c.density_limit})"
                return self._latch(sensors[i], why)
            meas[i], meas[i + 2] = ch["good"], ch["rate"]
        if meas[0] >= self.stop_hi:
            self.top_run += 1
            if self.top_run >= self.stop_n:
                why = f"upper_stop (pitch on the upper stop for {self.top_run} samples)"
                return self._latch(motors[0], why)
        else:
            self.top_run = 0
        if meas[0] <= self.stop_lo and u[0] >= self.limits[0] - c.saturation_band:
            self.low_run += 1
            if self.low_run >= self.stop_n:
                n = self.low_run
                why = f"lower_stop (pitch on the lower stop at full thrust for {n} samples)"
                return self._latch(motors[0], why)
        else:
            self.low_run = 0
        return None

    def _latch(self, sensor, why):
        self.latched = f"sensor guard: {sensor} failed rule {why}; 0 V"
        return self.latched

    def state(self):
        """The fields as the kernel's state array (a list of floats)."""
        import math

        g = [float(self.samples), *map(float, self.sat_run), float(self.top_run),
             float(self.low_run), *self.sat_err]  # fmt: skip
        for ch in self.ch:
            g += [0.0 if ch["good"] is None else 1.0, 0.0 if ch["good"] is None else ch["good"],
                  ch["rate"], ch["held"], ch["bad"], ch["dens"], ch["raw"], ch["same"],
                  ch["u_min"], ch["u_max"], ch["moved"],
                  math.nan if ch["drive"] is None else ch["drive"], *ch["counts"]]  # fmt: skip
        return [float(v) for v in g]


def slew_apply_oracle(last, max_step, u, exempt):
    """One sample of the slew limit on plain lists; return (u, hit, the largest |du| seen).

    Each voltage moves by at most ``max_step`` per sample beyond the way to 0 V (always
    allowed); an exempt sample passes unchanged.
    """
    out = list(u)
    hit = False
    steps = []
    for i in (0, 1):
        if not exempt:
            steps.append(abs(u[i] - last[i]))
            hi = max(last[i] + max_step[i], 0.0)
            lo = min(last[i] - max_step[i], 0.0)
            if u[i] > hi or u[i] < lo:
                out[i] = min(max(u[i], lo), hi)
                hit = True
    return out, hit, steps


def command_oracle(out, lim, last_good, exc_row, exc_scale):
    """The loop's command guard and excitation: (u, accepted)."""
    import math

    if not all(math.isfinite(v) and abs(v) <= m for v, m in zip(out, lim, strict=True)):
        return list(last_good), False
    u = list(out)
    if exc_row is not None:
        u = [min(max(u[i] + exc_scale * exc_row[i], -lim[i]), lim[i]) for i in (0, 1)]
    return u, True


# --- evoctl.runtime._window_kernels ----------------------------------------------------------


def window_finite_columns_oracle(w, m):
    """Whether every value of the first ``m`` columns of the rows ``w`` is a finite number."""
    return all(math.isfinite(v) for row in w for v in row[:m])


def window_flag_out_of_range_oracle(ring, column, bound, flags, lo, hi):
    """The flags with ``flags[k] = |ring[k][column]| > bound`` for lo <= k < hi, and the change
    in the number of True flags (NaN is within range)."""
    new = list(flags)
    for k in range(lo, hi):
        v = ring[k][column]
        new[k] = not math.isnan(v) and abs(v) > bound
    return new, sum(new) - sum(flags)
