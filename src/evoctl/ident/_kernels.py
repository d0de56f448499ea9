"""Numba kernels of the genetic identification (njit only; validation lives in the callers).

Model per output (docs/plant.md, linear model): ``angle = k . u / (s (s + a))`` with state
``[angle, rate]``, zero-order-hold discretised at ``ts`` in closed form. The kernels work on
windows that are already freed of their initial values and band-pass filtered (causally, from
zero state, the second-order sections ``sos`` of :class:`evoctl.ident.BandPass`).

The nuisance basis of one output (free responses to an initial angle, an initial rate and a
constant trim input) spans ``{1, t, p^k}`` with ``p = exp(-a ts)``; filtered, the first two do
not depend on ``a`` (:func:`_fixed_basis`, once per filter and length) and the third is a
first-order recursion on the filter's impulse response (:func:`_rate_basis`). It is projected
out of each output's prediction error by least squares, like MATLAB's
``InitialState='estimate'``.

Internal scratch arrays are signal-major (n_signals, n) so that the inner loops run over
contiguous memory; public inputs and outputs stay time-major (n, n_signals).

References
----------
Tan, Cheong, Peng, eq. 3-5 (prediction error and det criterion); Quanser ``HELI_2D_ABCD_eqns.m``
(structure of A and B); Giraud, Langou, Rozloznik, "The loss of orthogonality in the Gram-Schmidt
orthogonalization process", Comput. Math. Appl. 50, 2005 (reorthogonalisation, "twice is
enough"); A. Bjorck, "Solving linear least squares problems by Gram-Schmidt orthogonalization",
BIT 7, 1967 (the R of modified Gram-Schmidt is backward stable).
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._copy import copy1, copy2
from evoctl._jit import njit, njit_inline

_SERIES_X = 1.0e-2
"""Below this ``a ts`` the ZOH coefficients use their Taylor series (avoids cancellation)."""

_REPROJECT_RATIO = 1.0e-4
"""A projection (:func:`_project_out`) passes a second time when the first left less than this
fraction of the squared norm. One pass leaves an error of about ``sqrt(n) eps |x|`` (rounding of
the inner products and updates, n samples), which relative to the result's norm is
``sqrt(n) eps / sqrt(ratio)``: below 1e-12 for n = 1000 at this ratio, far below what the
criterion resolves. (Kahan and Parlett's 0.5, which keeps a basis orthogonal to working
precision, made every projection of a window with excluded segments pass twice: their
segments take 94-99.8 % of the norm.)"""

_RANK_TOL = 1.0e-12
"""A column whose residual norm after orthogonalisation is below this fraction of its norm is
treated as dependent (dropped), so that rank-deficient data give a finite criterion."""

DET_FLOOR = 1.0e-300
"""Smallest determinant used in the log (a perfect fit still gets a finite criterion)."""

BAD_CRITERION = 1.0e6
"""Criterion of a candidate whose prediction is not finite (worse than any finite log-det)."""


@njit
def _zoh_coeffs(a: float, ts: float) -> tuple[float, float, float, float]:
    """ZOH coefficients of ``1 / (s (s + a))`` with state ``[angle, rate]``.

    Returns ``(phi12, phi22, gam1, gam2)`` of ``x+ = [[1, phi12], [0, phi22]] x + [gam1, gam2] u``.
    """
    x = a * ts
    if abs(x) < _SERIES_X:
        # (1 - e^-x) / x and (x - 1 + e^-x) / x^2 by series: both lose digits by cancellation.
        f = 1.0 + x * (
            -1.0 / 2
            + x * (1.0 / 6 + x * (-1.0 / 24 + x * (1.0 / 120 + x * (-1.0 / 720 + x / 5040))))
        )
        h = 0.5 + x * (
            -1.0 / 6
            + x * (1.0 / 24 + x * (-1.0 / 120 + x * (1.0 / 720 + x * (-1.0 / 5040 + x / 40320))))
        )
    else:
        f = -math.expm1(-x) / x
        h = (x + math.expm1(-x)) / (x * x)
    phi12 = ts * f
    phi22 = math.exp(-x)
    gam1 = ts * ts * h
    gam2 = ts * f
    return phi12, phi22, gam1, gam2


@njit
def _simulate(a: float, ts: float, u: np.ndarray, out: np.ndarray) -> None:
    """Angle of ``1 / (s (s + a))`` driven by ``u`` (n,) from zero state, into ``out`` (n,).

    ``out[k]`` is the angle at sample ``k``; ``u[k]`` is held over ``[k ts, (k + 1) ts)``, so it
    first shows in ``out[k + 1]``.
    """
    phi12, phi22, gam1, gam2 = _zoh_coeffs(a, ts)
    x1 = 0.0
    x2 = 0.0
    for k in range(u.shape[0]):
        out[k] = x1
        uk = u[k]
        x1, x2 = x1 + phi12 * x2 + gam1 * uk, phi22 * x2 + gam2 * uk


@njit
def _simulate4(
    a_p: float, a_y: float, ts: float, u0: np.ndarray, u1: np.ndarray, out: np.ndarray
) -> None:
    """Simulate the four regressors at once into ``out`` (6, n).

    Rows 0, 1 get ``G_p u0``, ``G_p u1``; rows 3, 4 get ``G_y u0``, ``G_y u1`` (four independent
    recursions in one loop overlap in the processor's pipeline).
    """
    p12, p22, g1, g2 = _zoh_coeffs(a_p, ts)
    y12, y22, h1, h2 = _zoh_coeffs(a_y, ts)
    xa1 = xa2 = xb1 = xb2 = xc1 = xc2 = xd1 = xd2 = 0.0
    for k in range(u0.shape[0]):
        out[0, k] = xa1
        out[1, k] = xb1
        out[3, k] = xc1
        out[4, k] = xd1
        v0 = u0[k]
        v1 = u1[k]
        xa1, xa2 = xa1 + p12 * xa2 + g1 * v0, p22 * xa2 + g2 * v0
        xb1, xb2 = xb1 + p12 * xb2 + g1 * v1, p22 * xb2 + g2 * v1
        xc1, xc2 = xc1 + y12 * xc2 + h1 * v0, y22 * xc2 + h2 * v0
        xd1, xd2 = xd1 + y12 * xd2 + h1 * v1, y22 * xd2 + h2 * v1


@njit
def _sosfilt_rows(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Causal zero-state filtering of every row of ``x`` (m, n); returns a new (m, n) array.

    The arithmetic of ``scipy.signal.sosfilt`` with ``zi = 0`` (transposed direct form II, rows
    of ``sos`` are ``[b0, b1, b2, 1, a1, a2]``), one section after the other. Rows are filtered
    four at a time with their states in scalars: four independent recursions overlap in the
    processor's pipeline, where one alone would be bound by the latency of its multiply-adds.
    """
    out = x.copy()
    _sosfilt_rows_inplace(sos, out)
    return out


@njit
def _sosfilt_rows_inplace(sos: np.ndarray, out: np.ndarray) -> None:
    """:func:`_sosfilt_rows` overwriting its input ``out`` (m, n) with the result."""
    m, n = out.shape
    for s in range(sos.shape[0]):
        b0 = sos[s, 0]
        b1 = sos[s, 1]
        b2 = sos[s, 2]
        a1 = sos[s, 4]
        a2 = sos[s, 5]
        j = 0
        while j + 4 <= m:
            r0 = out[j]
            r1 = out[j + 1]
            r2 = out[j + 2]
            r3 = out[j + 3]
            p0 = p1 = p2 = p3 = 0.0  # z1 of each row
            q0 = q1 = q2 = q3 = 0.0  # z2 of each row
            for k in range(n):
                v0 = r0[k]
                v1 = r1[k]
                v2 = r2[k]
                v3 = r3[k]
                y0 = b0 * v0 + p0
                y1 = b0 * v1 + p1
                y2 = b0 * v2 + p2
                y3 = b0 * v3 + p3
                p0 = b1 * v0 - a1 * y0 + q0
                p1 = b1 * v1 - a1 * y1 + q1
                p2 = b1 * v2 - a1 * y2 + q2
                p3 = b1 * v3 - a1 * y3 + q3
                q0 = b2 * v0 - a2 * y0
                q1 = b2 * v1 - a2 * y1
                q2 = b2 * v2 - a2 * y2
                q3 = b2 * v3 - a2 * y3
                r0[k] = y0
                r1[k] = y1
                r2[k] = y2
                r3[k] = y3
            j += 4
        while j < m:
            r = out[j]
            z1 = 0.0
            z2 = 0.0
            for k in range(n):
                v = r[k]
                yk = b0 * v + z1
                z1 = b1 * v - a1 * yk + z2
                z2 = b2 * v - a2 * yk
                r[k] = yk
            j += 1


@njit
def _filter_window(u: np.ndarray, y: np.ndarray, sos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove the initial values, then band-pass: ``F (u - u[0])``, ``F (y - y[0])``, (n, 2).

    Removing the first sample makes the filtered signals start at zero (a smaller filter
    transient); what is left of the trim and the initial state is projected out later.
    """
    _, uf, yf = _filtered(u, y, sos)
    return uf, yf


@njit
def _filtered(
    u: np.ndarray, y: np.ndarray, sos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_filter_window`'s signals, as rows and as columns.

    Returns ``c`` (4, n), the rows ``[u_p, u_y, y_p, y_y]`` (what :func:`_columns` gives for
    ``uf`` and ``yf``), and ``uf``, ``yf`` (n, 2).
    """
    n = u.shape[0]
    c = np.empty((4, n))
    for k in range(n):
        c[0, k] = u[k, 0] - u[0, 0]
        c[1, k] = u[k, 1] - u[0, 1]
        c[2, k] = y[k, 0] - y[0, 0]
        c[3, k] = y[k, 1] - y[0, 1]
    _sosfilt_rows_inplace(sos, c)
    uf = np.empty((n, 2))
    yf = np.empty((n, 2))
    for k in range(n):
        uf[k, 0] = c[0, k]
        uf[k, 1] = c[1, k]
        yf[k, 0] = c[2, k]
        yf[k, 1] = c[3, k]
    return c, uf, yf


@njit
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Inner product of two vectors, with four partial sums.

    Strict IEEE order forbids the compiler to split a single sum, which would leave the loop
    bound by the latency of one addition.
    """
    return _dot_from(a, b, 0)


@njit_inline
def _dot_from(a: np.ndarray, b: np.ndarray, k0: int) -> float:
    """:func:`_dot` with the samples before ``k0`` (a multiple of four) left out of the sums.

    Where ``b`` is zero before ``k0``, the products left out are signed zeros, and adding a
    zero to a partial sum that started at +0.0 changes none of its bits: the same sum as
    :func:`_dot`'s. (Inlined: with ``k0 = 0`` it compiles to :func:`_dot`'s loop.)
    """
    n = a.shape[0]
    m = n - n % 4
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for k in range(k0, m, 4):
        s0 += a[k] * b[k]
        s1 += a[k + 1] * b[k + 1]
        s2 += a[k + 2] * b[k + 2]
        s3 += a[k + 3] * b[k + 3]
    for k in range(m, n):
        s0 += a[k] * b[k]
    return (s0 + s1) + (s2 + s3)


@njit
def _axpy(alpha: float, x: np.ndarray, y: np.ndarray) -> None:
    """``y += alpha x`` in place."""
    for k in range(y.shape[0]):
        y[k] += alpha * x[k]


@njit
def _dots3(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, x: np.ndarray
) -> tuple[float, float, float]:
    """``(_dot(a, x), _dot(b, x), _dot(c, x))``: the same sums, three in one loop.

    Each sum alone is bound by the latency of its additions; three overlap.
    """
    return _dots3_from(a, b, c, x, 0)


@njit_inline
def _dots3_from(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, x: np.ndarray, k0: int
) -> tuple[float, float, float]:
    """:func:`_dots3` with the samples before ``k0`` left out, as :func:`_dot_from`."""
    n = x.shape[0]
    m = n - n % 4
    a0 = a1 = a2 = a3 = 0.0
    b0 = b1 = b2 = b3 = 0.0
    c0 = c1 = c2 = c3 = 0.0
    for k in range(k0, m, 4):
        x0 = x[k]
        x1 = x[k + 1]
        x2 = x[k + 2]
        x3 = x[k + 3]
        a0 += a[k] * x0
        a1 += a[k + 1] * x1
        a2 += a[k + 2] * x2
        a3 += a[k + 3] * x3
        b0 += b[k] * x0
        b1 += b[k + 1] * x1
        b2 += b[k + 2] * x2
        b3 += b[k + 3] * x3
        c0 += c[k] * x0
        c1 += c[k + 1] * x1
        c2 += c[k + 2] * x2
        c3 += c[k + 3] * x3
    for k in range(m, n):
        a0 += a[k] * x[k]
        b0 += b[k] * x[k]
        c0 += c[k] * x[k]
    return (a0 + a1) + (a2 + a3), (b0 + b1) + (b2 + b3), (c0 + c1) + (c2 + c3)


@njit
def _dots_rows(q: np.ndarray, p: int, x: np.ndarray, d: np.ndarray, start: int) -> None:
    """``d[j] = _dot(q[j], x)`` for the rows ``j < p`` of ``q`` (finite), three rows a pass.

    ``x`` is zero before sample ``start`` (0 if nothing is known), and the products there are
    skipped (:func:`_dot_from`; the partial sums keep their samples: the loop starts at the
    multiple of four at or below ``start``), so the sums are :func:`_dot`'s to the last bit.
    """
    m = x.shape[0] - x.shape[0] % 4
    k0 = min(start - start % 4, m)
    j = 0
    while j + 3 <= p:
        d[j], d[j + 1], d[j + 2] = _dots3_from(q[j], q[j + 1], q[j + 2], x, k0)
        j += 3
    while j < p:
        d[j] = _dot_from(q[j], x, k0)
        j += 1


@njit
def _subtract_rows(q: np.ndarray, p: int, d: np.ndarray, x: np.ndarray) -> None:
    """``x += -d[j] q[j]`` for the rows ``j < p`` of ``q`` in turn, four rows per pass over ``x``.

    Every element sees the updates of :func:`_axpy` one row after the other, in the same order
    (the same bits), but ``x`` is loaded and stored once per four rows instead of once per row.
    """
    n = x.shape[0]
    j = 0
    while j + 4 <= p:
        a = q[j]
        b = q[j + 1]
        c = q[j + 2]
        e = q[j + 3]
        da = -d[j]
        db = -d[j + 1]
        dc = -d[j + 2]
        de = -d[j + 3]
        for k in range(n):
            v = x[k]
            v += da * a[k]
            v += db * b[k]
            v += dc * c[k]
            v += de * e[k]
            x[k] = v
        j += 4
    while j < p:
        _axpy(-d[j], q[j], x)
        j += 1


@njit
def _normalise_or_zero(x: np.ndarray, norm0: float) -> float:
    """Scale ``x`` to unit norm and return its norm; zero it (return 0) if it is negligible."""
    return _scale_or_zero(x, math.sqrt(_dot(x, x)), norm0)


@njit
def _scale_or_zero(x: np.ndarray, norm: float, norm0: float) -> float:
    """:func:`_normalise_or_zero` of ``x`` whose norm ``norm`` the caller already has."""
    if norm == 0.0 or norm <= _RANK_TOL * norm0:
        for k in range(x.shape[0]):
            x[k] = 0.0
        return 0.0
    for k in range(x.shape[0]):
        x[k] /= norm
    return norm


@njit
def _fixed_basis(sos: np.ndarray, ts: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Build the part of the nuisance basis that does not depend on the damping rate.

    The free responses of ``1 / (s (s + a))`` (unit initial angle, unit initial rate) and its
    response to a constant input span ``{1, t, p^k}`` with ``t = k ts`` and ``p = e^{-a ts}``
    (for ``a > 0``). Filtered, ``F 1`` and ``F t`` are the same for every ``a``; ``F p^k`` is a
    first-order recursion on the filter's impulse response ``h`` (see :func:`_rate_basis`).

    Returns
    -------
    q0 : ndarray, shape (2, n)
        Orthonormal basis of ``{F 1, F t}`` (rows).
    h : ndarray, shape (n,)
        Impulse response of the filter.
    """
    x = np.zeros((3, n))
    for k in range(n):
        x[0, k] = 1.0
        x[1, k] = k * ts
    x[2, 0] = 1.0
    f = _sosfilt_rows(sos, x)
    q0 = np.empty((2, n))
    for k in range(n):
        q0[0, k] = f[0, k]
        q0[1, k] = f[1, k]
    _normalise_or_zero(q0[0], math.sqrt(_dot(q0[0], q0[0])))
    norm0 = math.sqrt(_dot(q0[1], q0[1]))
    for _ in range(2):  # "twice is enough" for orthogonality to working precision
        _axpy(-_dot(q0[0], q0[1]), q0[0], q0[1])
    _normalise_or_zero(q0[1], norm0)
    return q0, f[2].copy()


@njit
def _rate_rows(q0: np.ndarray, starts: np.ndarray, out: np.ndarray) -> None:
    """Shift row 0 of ``out`` to the later ``starts``, then orthonormalise the rows.

    Row 0 holds the response from sample 0; each row is orthonormalised against ``q0`` and the
    rows before it (:func:`_rate_basis`).
    """
    n = out.shape[1]
    base = out[0]
    for r in range(out.shape[0] - 1, -1, -1):
        s = starts[r]
        row = out[r]
        if r > 0:
            for k in range(n):
                row[k] = base[k - s] if k >= s else 0.0
    for r in range(out.shape[0]):
        row = out[r]
        norm0 = math.sqrt(_dot(row, row))
        for _ in range(2):
            for i in range(q0.shape[0]):
                _axpy(-_dot(q0[i], row), q0[i], row)
            for i in range(r):
                _axpy(-_dot(out[i], row), out[i], row)
        _normalise_or_zero(row, norm0)


@njit
def _rate_basis(
    a_p: float,
    a_y: float,
    ts: float,
    q0: np.ndarray,
    h: np.ndarray,
    starts: np.ndarray,
    out_p: np.ndarray,
    out_y: np.ndarray,
) -> None:
    """Rate-dependent nuisance vectors for ``a_p`` into ``out_p`` and ``a_y`` into ``out_y``.

    Row ``r`` of ``out`` (n_starts, n) is ``F p^(k - s)`` from sample ``s = starts[r]`` on (zero
    before), ``p = exp(-a ts)``: the filtered free response of the rate from that sample,
    orthonormalised against ``q0`` and the rows before it. ``F p^k = sum_j h_j p^(k-j)`` obeys
    ``g_k = p g_(k-1) + h_k``, and the filter is time-invariant, so a later start is the same
    recursion shifted. A vector that ``q0`` and the earlier rows already span (``a`` near 0,
    where ``p^k`` tends to ``1 - a t``) becomes zero. The two recursions share one loop: each
    alone is bound by the latency of its multiply-add, together they overlap.
    """
    pp = math.exp(-a_p * ts)
    py = math.exp(-a_y * ts)
    n = h.shape[0]
    gp = 0.0
    gy = 0.0
    base_p = out_p[0]
    base_y = out_y[0]
    for k in range(n):
        hk = h[k]
        gp = pp * gp + hk
        gy = py * gy + hk
        base_p[k] = gp
        base_y[k] = gy
    _rate_rows(q0, starts, out_p)
    _rate_rows(q0, starts, out_y)


@njit
def _project_out(q0: np.ndarray, q3: np.ndarray, x: np.ndarray) -> None:
    """Remove from ``x`` (n,) its components along the rows of ``q0`` and ``q3``, in place.

    Classical Gram-Schmidt with one reorthogonalisation when the first pass left less than
    :data:`_REPROJECT_RATIO` of the squared norm (data that start in motion are mostly
    nuisance, and then the second pass restores the digits the first one cancelled). The rows
    of ``q0`` and ``q3`` together are orthonormal (or zero).
    """
    n = x.shape[0]
    m0 = q0.shape[0]
    m3 = q3.shape[0]
    d = np.empty(m0 + m3)
    before = _dot(x, x)
    m = m0 + m3
    for _ in range(2):
        i = 0
        while i + 3 <= m:  # the products are independent: three at a time
            a = q0[i] if i < m0 else q3[i - m0]
            b = q0[i + 1] if i + 1 < m0 else q3[i + 1 - m0]
            c = q0[i + 2] if i + 2 < m0 else q3[i + 2 - m0]
            d[i], d[i + 1], d[i + 2] = _dots3(a, b, c, x)
            i += 3
        while i < m:
            d[i] = _dot(q0[i] if i < m0 else q3[i - m0], x)
            i += 1
        if m0 == 2 and m3 == 1:  # the common case, fused into one pass
            a = q0[0]
            b = q0[1]
            c = q3[0]
            da, db, dc = d[0], d[1], d[2]
            for k in range(n):
                x[k] -= da * a[k] + db * b[k] + dc * c[k]
        else:
            _subtract_rows(q0, m0, d, x)
            _subtract_rows(q3, m3, d[m0:], x)
        after = _dot(x, x)
        if after >= _REPROJECT_RATIO * before:
            break
        before = after


@njit
def _dots3_rows2(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, a: np.ndarray, b: np.ndarray, d: np.ndarray, i: int
) -> None:
    """``d[:, i] = _dots3(x, y, z, a)`` and ``d[:, i + 1] = _dots3(x, y, z, b)`` in one pass.

    The same six sums (four partial sums each, in the same order), reading ``x``, ``y`` and
    ``z`` once for both rows.
    """
    n = x.shape[0]
    m = n - n % 4
    xa0 = xa1 = xa2 = xa3 = 0.0
    ya0 = ya1 = ya2 = ya3 = 0.0
    za0 = za1 = za2 = za3 = 0.0
    xb0 = xb1 = xb2 = xb3 = 0.0
    yb0 = yb1 = yb2 = yb3 = 0.0
    zb0 = zb1 = zb2 = zb3 = 0.0
    for k in range(0, m, 4):
        a0 = a[k]
        a1 = a[k + 1]
        a2 = a[k + 2]
        a3 = a[k + 3]
        b0 = b[k]
        b1 = b[k + 1]
        b2 = b[k + 2]
        b3 = b[k + 3]
        x0 = x[k]
        x1 = x[k + 1]
        x2 = x[k + 2]
        x3 = x[k + 3]
        y0 = y[k]
        y1 = y[k + 1]
        y2 = y[k + 2]
        y3 = y[k + 3]
        z0 = z[k]
        z1 = z[k + 1]
        z2 = z[k + 2]
        z3 = z[k + 3]
        xa0 += x0 * a0
        xa1 += x1 * a1
        xa2 += x2 * a2
        xa3 += x3 * a3
        ya0 += y0 * a0
        ya1 += y1 * a1
        ya2 += y2 * a2
        ya3 += y3 * a3
        za0 += z0 * a0
        za1 += z1 * a1
        za2 += z2 * a2
        za3 += z3 * a3
        xb0 += x0 * b0
        xb1 += x1 * b1
        xb2 += x2 * b2
        xb3 += x3 * b3
        yb0 += y0 * b0
        yb1 += y1 * b1
        yb2 += y2 * b2
        yb3 += y3 * b3
        zb0 += z0 * b0
        zb1 += z1 * b1
        zb2 += z2 * b2
        zb3 += z3 * b3
    for k in range(m, n):
        xa0 += x[k] * a[k]
        ya0 += y[k] * a[k]
        za0 += z[k] * a[k]
        xb0 += x[k] * b[k]
        yb0 += y[k] * b[k]
        zb0 += z[k] * b[k]
    d[0, i] = (xa0 + xa1) + (xa2 + xa3)
    d[1, i] = (ya0 + ya1) + (ya2 + ya3)
    d[2, i] = (za0 + za1) + (za2 + za3)
    d[0, i + 1] = (xb0 + xb1) + (xb2 + xb3)
    d[1, i + 1] = (yb0 + yb1) + (yb2 + yb3)
    d[2, i + 1] = (zb0 + zb1) + (zb2 + zb3)


@njit
def _project_out3(
    q0: np.ndarray, q3: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray
) -> None:
    """:func:`_project_out` of ``x``, ``y`` and ``z`` with the same rows: the same numbers.

    While all three vectors need the pass, each basis row is read once for the three inner
    products and once for the three updates (in the order of :func:`_project_out`, so every
    element sees the same operations); a vector whose first pass suffices leaves the others to
    finish on their own.
    """
    n = x.shape[0]
    m0 = q0.shape[0]
    m3 = q3.shape[0]
    m = m0 + m3
    vs = (x, y, z)
    d = np.empty((3, m))
    before = np.array([_dot(x, x), _dot(y, y), _dot(z, z)])
    active = np.ones(3, dtype=np.bool_)
    for _ in range(2):
        if active[0] and active[1] and active[2]:
            i = 0
            while i + 2 <= m:
                a = q0[i] if i < m0 else q3[i - m0]
                b = q0[i + 1] if i + 1 < m0 else q3[i + 1 - m0]
                _dots3_rows2(x, y, z, a, b, d, i)
                i += 2
            if i < m:
                a = q0[i] if i < m0 else q3[i - m0]
                # a * x == x * a exactly: these are the dots of a with x, y and z
                d[0, i], d[1, i], d[2, i] = _dots3(x, y, z, a)
        else:
            for j in range(3):
                if active[j]:
                    v = vs[j]
                    i = 0
                    while i + 3 <= m:
                        a = q0[i] if i < m0 else q3[i - m0]
                        b = q0[i + 1] if i + 1 < m0 else q3[i + 1 - m0]
                        c = q0[i + 2] if i + 2 < m0 else q3[i + 2 - m0]
                        d[j, i], d[j, i + 1], d[j, i + 2] = _dots3(a, b, c, v)
                        i += 3
                    while i < m:
                        d[j, i] = _dot(q0[i] if i < m0 else q3[i - m0], v)
                        i += 1
        if m0 == 2 and m3 == 1:  # the fused update of _project_out's common case
            a = q0[0]
            b = q0[1]
            c = q3[0]
            for j in range(3):
                if active[j]:
                    v = vs[j]
                    da, db, dc = d[j, 0], d[j, 1], d[j, 2]
                    for k in range(n):
                        v[k] -= da * a[k] + db * b[k] + dc * c[k]
        elif active[0] and active[1] and active[2]:
            # Two rows a pass: each element gets the two updates in turn, as one by one.
            i = 0
            while i + 2 <= m:
                a = q0[i] if i < m0 else q3[i - m0]
                b = q0[i + 1] if i + 1 < m0 else q3[i + 1 - m0]
                ax = -d[0, i]
                ay = -d[1, i]
                az = -d[2, i]
                bx = -d[0, i + 1]
                by = -d[1, i + 1]
                bz = -d[2, i + 1]
                for k in range(n):
                    ak = a[k]
                    bk = b[k]
                    vx = x[k] + ax * ak
                    vy = y[k] + ay * ak
                    vz = z[k] + az * ak
                    x[k] = vx + bx * bk
                    y[k] = vy + by * bk
                    z[k] = vz + bz * bk
                i += 2
            if i < m:
                a = q0[i] if i < m0 else q3[i - m0]
                ax = -d[0, i]
                ay = -d[1, i]
                az = -d[2, i]
                for k in range(n):
                    ak = a[k]
                    x[k] += ax * ak
                    y[k] += ay * ak
                    z[k] += az * ak
        else:
            for j in range(3):
                if active[j]:
                    v = vs[j]
                    _subtract_rows(q0, m0, d[j], v)
                    _subtract_rows(q3, m3, d[j, m0:], v)
        for j in range(3):
            if active[j]:
                v = vs[j]
                after = _dot(v, v)
                if after >= _REPROJECT_RATIO * before[j]:
                    active[j] = False
                else:
                    before[j] = after
        if not (active[0] or active[1] or active[2]):
            break


SEGMENT_ROWS = 24
"""Most nuisance rows per excluded segment for its free output (see :func:`_segment_basis`)."""


@njit
def _segment_basis(sos: np.ndarray, n: int, q0: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Nuisance rows that leave the outputs free on ``segments`` and restart their state after.

    For each segment ``[k0, k1]`` (inclusive sample indices, one row of ``segments``): the
    output there is a free parameter, spanned by filtered hat functions on knots ``c`` samples
    apart (``c = 1``, one unit impulse per sample, for segments of up to
    :data:`SEGMENT_ROWS` samples; longer segments, whose unexplained part is the smooth
    response to an unmeasured torque, get at most that many piecewise-linear rows), and the
    filtered unit step from ``k1 + 1`` (a new initial angle after it; the new initial rate is
    the rate-dependent row that :func:`_rate_basis` adds for the start ``k1 + 1``). Returns
    ``q0``'s rows followed by the new ones, all orthonormalised (dependent ones zero).

    The filter is time-invariant and starts from zero state, so rows of the same shape are the
    same filtered sequence shifted: only the distinct shapes (the impulse, or the full hat and
    the hats cut by the segment's ends, and the step) are filtered, each once.
    """
    count = 0
    for j in range(segments.shape[0]):
        length = segments[j, 1] - segments[j, 0] + 1
        c = (length + SEGMENT_ROWS - 1) // SEGMENT_ROWS
        count += (length - 1) // c + 1 + (1 if length % c != 1 and c > 1 else 0)
        if segments[j, 1] + 1 < n:
            count += 1
    m0 = q0.shape[0]
    # Each row: first and last sample of its support, its knot, its knot spacing (0: step).
    lo = np.empty(count, dtype=np.int64)
    hi = np.empty(count, dtype=np.int64)
    at = np.empty(count, dtype=np.int64)
    cs = np.empty(count, dtype=np.int64)
    r = 0
    for j in range(segments.shape[0]):
        k0 = segments[j, 0]
        k1 = segments[j, 1]
        length = k1 - k0 + 1
        c = (length + SEGMENT_ROWS - 1) // SEGMENT_ROWS
        knot = k0
        while r < count:
            lo[r] = max(k0, knot - c + 1)
            hi[r] = min(k1, knot + c - 1)
            at[r] = knot
            cs[r] = c
            r += 1
            if knot >= k1:
                break
            knot = min(knot + c, k1)
        if k1 + 1 < n:
            lo[r] = k1 + 1
            hi[r] = n - 1
            at[r] = k1 + 1
            cs[r] = 0
            r += 1
    # Distinct shapes (support length, knot offset, spacing), each placed at sample 0.
    shape = np.empty(count, dtype=np.int64)
    n_shapes = 0
    first = np.empty(count, dtype=np.int64)  # a row of each shape
    for i in range(r):
        shape[i] = -1
        for t in range(n_shapes):
            f0 = first[t]
            same_hat = hi[i] - lo[i] == hi[f0] - lo[f0] and at[i] - lo[i] == at[f0] - lo[f0]
            if cs[i] == cs[f0] and (cs[i] == 0 or same_hat):
                shape[i] = t
                break
        if shape[i] < 0:
            first[n_shapes] = i
            shape[i] = n_shapes
            n_shapes += 1
    # Rows of zeros up to the next multiple of four where that saves time: the filter runs four
    # rows at a time in one loop (independent recursions, the same operations per row), and one
    # such pass costs less than two or three rows alone.
    n_rows = n_shapes + (4 - n_shapes % 4 if n_shapes % 4 >= 2 else 0)
    raw = np.zeros((n_rows, n))
    for t in range(n_shapes):
        i = first[t]
        if cs[i] == 0:
            for k in range(n):
                raw[t, k] = 1.0
        else:
            c = cs[i]
            off = at[i] - lo[i]
            for k in range(hi[i] - lo[i] + 1):
                raw[t, k] = 1.0 - abs(k - off) / c
    f = _sosfilt_rows(sos, raw)
    q = np.empty((m0 + r, n))
    copy2(q[:m0], q0)
    for i in range(r):
        row = q[m0 + i]
        s = lo[i]
        proto = f[shape[i]]
        for k in range(s):
            row[k] = 0.0
        for k in range(s, n):
            row[k] = proto[k - s]
        norm0 = math.sqrt(_dot(row, row))
        _orthogonalise_twice(q, m0 + i, row, s)
        _normalise_or_zero(row, norm0)
    return q


@njit
def _orthogonalise_twice(q: np.ndarray, p: int, x: np.ndarray, start: int) -> None:
    """Remove from ``x`` (n,) its components along the rows ``q[:p]`` (orthonormal or zero).

    Classical Gram-Schmidt, always twice ("twice is enough": the result is orthogonal to the
    rows to working precision, as for the modified algorithm run twice). All inner products of
    a pass are taken from the same ``x``, three rows at a time, so that they overlap in the
    processor's pipeline where the modified algorithm's chain of inner product and update
    cannot; the updates go four rows a pass (:func:`_subtract_rows`). ``x`` is zero before
    sample ``start`` (the first pass's products there are skipped, :func:`_dots_rows`): the
    same bits as with ``start = 0``.
    """
    d = np.empty(p)
    _dots_rows(q, p, x, d, start)
    _subtract_rows(q, p, d, x)
    # The second pass over all samples: _dots3's loop from sample 0 (the compiler does better
    # with it than with _dots_rows's loop from a variable start: the segment basis of a
    # recorded run took about 15 % longer so).
    j = 0
    while j + 3 <= p:
        d[j], d[j + 1], d[j + 2] = _dots3(q[j], q[j + 1], q[j + 2], x)
        j += 3
    while j < p:
        d[j] = _dot(q[j], x)
        j += 1
    _subtract_rows(q, p, d, x)


@njit
def _log_det2(s11: float, s22: float, s12: float) -> float:
    """``log(s11 s22 - s12^2)`` with a floor; ``BAD_CRITERION`` if it is not finite."""
    det = s11 * s22 - s12 * s12
    if not math.isfinite(det):
        return BAD_CRITERION
    if det < DET_FLOOR:
        det = DET_FLOOR
    return math.log(det)


@njit
def _errors_one(
    uf0: np.ndarray,
    uf1: np.ndarray,
    yf0: np.ndarray,
    yf1: np.ndarray,
    ts: float,
    q0: np.ndarray,
    h: np.ndarray,
    starts: np.ndarray,
    params: np.ndarray,
    work: np.ndarray,
    qp: np.ndarray,
    qy: np.ndarray,
) -> None:
    """Projected prediction errors of one candidate into ``work[1]`` (pitch), ``work[2]`` (yaw).

    ``work`` is scratch (3, n) (row 0 unused); ``qp`` and ``qy`` (n_starts, n) receive the
    rate-dependent nuisance rows.
    """
    _rate_basis(params[4], params[5], ts, q0, h, starts, qp, qy)
    _errors_given(uf0, uf1, yf0, yf1, ts, q0, params, work, qp, qy)


@njit
def _errors_given(
    uf0: np.ndarray,
    uf1: np.ndarray,
    yf0: np.ndarray,
    yf1: np.ndarray,
    ts: float,
    q0: np.ndarray,
    params: np.ndarray,
    work: np.ndarray,
    qp: np.ndarray,
    qy: np.ndarray,
) -> None:
    """:func:`_errors_one` with the rate-dependent rows ``qp``, ``qy`` already computed.

    ``qp`` and ``qy`` must be :func:`_rate_basis` of ``params[4]``, ``params[5]`` on ``q0``.
    """
    n = uf0.shape[0]
    k11, k12, k21, k22, a_p, a_y = params[0], params[1], params[2], params[3], params[4], params[5]
    ep = work[1]
    ey = work[2]
    # The two outputs' simulations (_simulate's recursion) in one loop: the same numbers, the
    # two latency-bound recursions overlapped.
    p12, p22, g1, g2 = _zoh_coeffs(a_p, ts)
    y12, y22, h1, h2 = _zoh_coeffs(a_y, ts)
    xa1 = xa2 = xb1 = xb2 = 0.0
    for k in range(n):
        ep[k] = yf0[k] - xa1
        ey[k] = yf1[k] - xb1
        va = k11 * uf0[k] + k12 * uf1[k]
        vb = k21 * uf0[k] + k22 * uf1[k]
        xa1, xa2 = xa1 + p12 * xa2 + g1 * va, p22 * xa2 + g2 * va
        xb1, xb2 = xb1 + y12 * xb2 + h1 * vb, y22 * xb2 + h2 * vb
    _project_out(q0, qp, ep)
    _project_out(q0, qy, ey)


@njit
def _columns(uf: np.ndarray, yf: np.ndarray) -> np.ndarray:
    """``[uf0, uf1, yf0, yf1]`` as contiguous rows (4, n)."""
    n = uf.shape[0]
    c = np.empty((4, n))
    for k in range(n):
        c[0, k] = uf[k, 0]
        c[1, k] = uf[k, 1]
        c[2, k] = yf[k, 0]
        c[3, k] = yf[k, 1]
    return c


@njit
def _criterion_batch_sim(
    uf: np.ndarray,
    yf: np.ndarray,
    ts: float,
    q0: np.ndarray,
    h: np.ndarray,
    starts: np.ndarray,
    params: np.ndarray,
) -> np.ndarray:
    """Eq. 5 for a population by simulating each candidate (both structures).

    Parameters
    ----------
    uf, yf : ndarray, shape (n, 2)
        Filtered inputs [V_p, V_y] (V) and outputs [pitch, yaw] (rad).
    ts : float
        Sampling period (s).
    q0, h : ndarray, shapes (m, n) and (n,)
        From :func:`_fixed_basis` (m = 2), or :func:`_segment_basis`, for the filter that made
        ``uf`` and ``yf``.
    starts : ndarray of int64, shape (n_starts,)
        Samples from which a rate-dependent free response is estimated (``[0]``, plus the
        restarts after excluded segments).
    params : ndarray, shape (n_individuals, 6)
        Columns ``k11, k12, k21, k22, a_p, a_y``.

    Returns
    -------
    ndarray, shape (n_individuals,)
        ``log det`` of the covariance of the projected prediction error.
    """
    n = uf.shape[0]
    n_ind = params.shape[0]
    out = np.empty(n_ind)
    c = _columns(uf, yf)
    work = np.empty((3, n))
    qp = np.empty((starts.shape[0], n))
    qy = np.empty((starts.shape[0], n))
    for i in range(n_ind):
        ok = True
        for j in range(6):
            if not math.isfinite(params[i, j]):
                ok = False
        if not ok:
            out[i] = BAD_CRITERION
            continue
        _errors_one(c[0], c[1], c[2], c[3], ts, q0, h, starts, params[i], work, qp, qy)
        ep = work[1]
        ey = work[2]
        out[i] = _log_det2(_dot(ep, ep) / n, _dot(ey, ey) / n, _dot(ep, ey) / n)
    return out


@njit
def _residuals_one(
    uf: np.ndarray,
    yf: np.ndarray,
    ts: float,
    q0: np.ndarray,
    h: np.ndarray,
    starts: np.ndarray,
    params: np.ndarray,
) -> np.ndarray:
    """Projected prediction error (n, 2) of one candidate ``params`` (6,), for fit and plots."""
    qp, qy = _rates(params[4], params[5], ts, q0, h, starts)
    return _residuals_given(_columns(uf, yf), ts, q0, qp, qy, params)


@njit
def _rates(
    a_p: float, a_y: float, ts: float, q0: np.ndarray, h: np.ndarray, starts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Compute the rate-dependent nuisance rows (n_starts, n) of both outputs (_rate_basis).

    They depend on the window only through its basis (``q0``, ``h``, ``starts``), not on its
    data: a caller may keep them for the next window with the same basis and rates.
    """
    n = h.shape[0]
    qp = np.empty((starts.shape[0], n))
    qy = np.empty((starts.shape[0], n))
    _rate_basis(a_p, a_y, ts, q0, h, starts, qp, qy)
    return qp, qy


@njit
def _residuals_given(
    c: np.ndarray, ts: float, q0: np.ndarray, qp: np.ndarray, qy: np.ndarray, params: np.ndarray
) -> np.ndarray:
    """:func:`_residuals_one` from the columns ``c`` (:func:`_columns`) and :func:`_rates`."""
    n = c.shape[1]
    work = np.empty((3, n))
    _errors_given(c[0], c[1], c[2], c[3], ts, q0, params, work, qp, qy)
    e = np.empty((n, 2))
    for k in range(n):
        e[k, 0] = work[1, k]
        e[k, 1] = work[2, k]
    return e


@njit
def _window_factor(
    uf: np.ndarray,
    yf: np.ndarray,
    ts: float,
    q0: np.ndarray,
    h: np.ndarray,
    starts: np.ndarray,
    a_p: float,
    a_y: float,
) -> np.ndarray:
    """Triangular factor (6, 6) of the projected regressors for fixed ``a_p``, ``a_y``.

    With ``S_p1 = G_p uf[:, 0]``, ``S_p2 = G_p uf[:, 1]`` (pitch channel) and ``S_y1``, ``S_y2``
    (yaw channel), every candidate's projected prediction errors are ``e_p = W c_p`` and
    ``e_y = W c_y`` with ``W = [P_p S_p1, P_p S_p2, P_p yf_p, P_y S_y1, P_y S_y2, P_y yf_y]``,
    ``c_p = [-k11, -k12, 1, 0, 0, 0]`` and ``c_y = [0, 0, 0, -k21, -k22, 1]``; ``P`` projects out
    the nuisance basis. The returned ``R`` has ``W = Q R`` with orthonormal ``Q``, so that
    ``||e||^2 = ||R c||^2`` without forming the ill-conditioned Gram matrix ``W^T W``.
    """
    qp, qy = _rates(a_p, a_y, ts, q0, h, starts)
    return _factor_given(_columns(uf, yf), ts, q0, qp, qy, a_p, a_y)


@njit
def _factor_given(
    c: np.ndarray, ts: float, q0: np.ndarray, qp: np.ndarray, qy: np.ndarray, a_p: float, a_y: float
) -> np.ndarray:
    """:func:`_window_factor` from the columns ``c`` (:func:`_columns`) and :func:`_rates`."""
    return _factor_of(_projected_given(c, ts, q0, qp, qy, a_p, a_y))


@njit
def _projected_given(
    c: np.ndarray, ts: float, q0: np.ndarray, qp: np.ndarray, qy: np.ndarray, a_p: float, a_y: float
) -> np.ndarray:
    """Return the projected regressors ``W`` (6, n) of :func:`_window_factor` (as rows).

    Rows ``P_p S_p1, P_p S_p2, P_p yf_p, P_y S_y1, P_y S_y2, P_y yf_y``; from the columns ``c``
    (:func:`_columns`) and the rate-dependent rows :func:`_rates` of ``a_p``, ``a_y``.
    """
    n = c.shape[1]
    w = np.empty((6, n))
    _simulate4(a_p, a_y, ts, c[0], c[1], w)
    copy1(w[2], c[2])
    copy1(w[5], c[3])
    _project_out3(q0, qp, w[0], w[1], w[2])
    _project_out3(q0, qy, w[3], w[4], w[5])
    return w


@njit
def _residuals_of(w: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Projected prediction error (n, 2) of ``params`` (6,) from :func:`_projected_given`.

    The error is linear in the gains: ``e_p = W_2 - k11 W_0 - k12 W_1`` and
    ``e_y = W_5 - k21 W_3 - k22 W_4``, for a model with the damping rates ``W`` was made with
    (the same error as :func:`_residuals_given` up to rounding, without simulating and
    projecting again).
    """
    n = w.shape[1]
    k11, k12, k21, k22 = params[0], params[1], params[2], params[3]
    e = np.empty((n, 2))
    for k in range(n):
        e[k, 0] = w[2, k] - k11 * w[0, k] - k12 * w[1, k]
        e[k, 1] = w[5, k] - k21 * w[3, k] - k22 * w[4, k]
    return e


@njit
def _factor_of(projected: np.ndarray) -> np.ndarray:
    """Return the triangular factor (6, 6) of :func:`_window_factor` from ``W``."""
    w = projected.copy()
    n = w.shape[1]
    # Modified Gram-Schmidt, keeping R, with a reorthogonalisation where the first pass left
    # less than _REPROJECT_RATIO of the squared norm (as in _project_out). Only R is used, and
    # the R of modified Gram-Schmidt is that of a matrix within a few eps of W (Bjorck, 1967),
    # orthogonal Q or not; the data column of each output, mostly explained by its regressors,
    # keeps 0.1-6 % of its squared norm.
    r = np.zeros((6, 6))
    for j in range(6):
        before = _dot(w[j], w[j])
        norm0 = math.sqrt(before)
        for _ in range(2):
            for i in range(j):
                d = _dot(w[i], w[j])
                r[i, j] += d
                _axpy(-d, w[i], w[j])
            after = _dot(w[j], w[j])
            if after >= _REPROJECT_RATIO * before:
                break
            before = after
        # A dependent column (e.g. a silent input) gets a zero Q row and R diagonal: W = Q R
        # still holds to working precision, so R c still gives the error norms. ``after`` is
        # the squared norm of the column as it stands.
        r[j, j] = _scale_or_zero(w[j], math.sqrt(after), norm0)
    scale = 1.0 / math.sqrt(n)
    for i in range(6):
        for j in range(6):
            r[i, j] *= scale
    return r


@njit
def _criterion_batch_factor(r: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Eq. 5 for a population from the window factor: O(1) per candidate.

    Parameters
    ----------
    r : ndarray, shape (6, 6)
        Output of :func:`_window_factor` (already scaled by ``1 / sqrt(n)``).
    k : ndarray, shape (n_individuals, >= 4)
        Columns ``k11, k12, k21, k22`` (further columns are ignored).

    Returns
    -------
    ndarray, shape (n_individuals,)

    Notes
    -----
    With ``p = R c_p`` and ``q = R c_y`` the covariance is ``[[p.p, p.q], [p.q, q.q]]`` and its
    determinant is, by Lagrange's identity, ``sum_{i<j} (p_i q_j - p_j q_i)^2``: a sum of
    squares, never negative and free of the cancellation of ``p.p q.q - (p.q)^2``.
    """
    n_ind = k.shape[0]
    out = np.empty(n_ind)
    p = np.empty(6)
    q = np.empty(6)
    for i in range(n_ind):
        cp0 = -k[i, 0]
        cp1 = -k[i, 1]
        cy3 = -k[i, 2]
        cy4 = -k[i, 3]
        for row in range(6):
            p[row] = r[row, 0] * cp0 + r[row, 1] * cp1 + r[row, 2]
            q[row] = r[row, 3] * cy3 + r[row, 4] * cy4 + r[row, 5]
        det = 0.0
        for a in range(6):
            for b in range(a + 1, 6):
                t = p[a] * q[b] - p[b] * q[a]
                det += t * t
        if not math.isfinite(det):
            out[i] = BAD_CRITERION
        else:
            out[i] = math.log(max(det, DET_FLOOR))
    return out


@njit
def _decode(
    genes: np.ndarray, columns: np.ndarray, log: np.ndarray, fixed: np.ndarray
) -> np.ndarray:
    """Decode genes (P, G) into models (P, 6).

    Each row is ``fixed`` with gene ``g`` in column ``columns[g]``, exponentiated where
    ``log[g]`` (parameters evolved as logarithms).
    """
    n_ind, n_genes = genes.shape
    out = np.empty((n_ind, 6))
    for i in range(n_ind):
        for j in range(6):
            out[i, j] = fixed[j]
        for g in range(n_genes):
            v = genes[i, g]
            out[i, columns[g]] = math.exp(v) if log[g] else v
    return out


@njit
def _loop_decode(genes: np.ndarray, args: tuple, out: np.ndarray) -> None:
    """:func:`_decode` for the GA's compiled loop: ``args`` = (columns, log, fixed, factor)."""
    copy2(out, _decode(genes, args[0], args[1], args[2]))


@njit
def _loop_rate(models: np.ndarray, args: tuple, out: np.ndarray) -> None:
    """:func:`_criterion_batch_factor` for the GA's compiled loop (``args`` as above)."""
    copy1(out, _criterion_batch_factor(args[3], models))


@njit
def _median(x: np.ndarray) -> float:
    """Median of ``x`` (n,), n >= 1, as ``np.median``; NaN if any value is NaN. Sorts ``x``.

    Written out (an insertion sort: a few dozen chunks) rather than ``np.median``: loading a
    kernel that calls numba's ``np.median`` imports ``numba.np.arraymath`` (about 0.2 s of every
    cached run's start-up), as the environment of its machine code lives there.
    """
    n = x.shape[0]
    for i in range(n):
        if math.isnan(x[i]):
            return math.nan
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] > v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v
    half = n // 2
    if n % 2 == 0:
        return (x[half - 1] + x[half]) / 2
    return float(x[half])


@njit
def _chunk_ratios(e: np.ndarray, size: int, free: np.ndarray) -> np.ndarray:
    """Largest ratio over the outputs of each chunk's mean-square error to the median chunk's.

    ``e`` (n, 2) is a residual, ``size`` the chunk length (the last chunk takes the remainder),
    ``free`` (n_chunks,) marks the chunks that take part (the others get ratio 0). Returns
    (n_chunks,); all zero if fewer than five chunks are free or a median is not positive.
    """
    n = e.shape[0]
    n_chunks = n // size
    ms = np.zeros((n_chunks, 2))
    for j in range(n_chunks):
        a = j * size
        b = n if j == n_chunks - 1 else a + size
        for i in range(2):
            s = 0.0
            for k in range(a, b):
                s += e[k, i] * e[k, i]
            ms[j, i] = s / (b - a)
    out = np.zeros(n_chunks)
    count = 0
    for j in range(n_chunks):
        if free[j]:
            count += 1
    if count < 5:
        return out
    for i in range(2):
        vals = np.empty(count)
        c = 0
        for j in range(n_chunks):
            if free[j]:
                vals[c] = ms[j, i]
                c += 1
        med = _median(vals)
        if not med > 0.0:
            return np.zeros(n_chunks)
        for j in range(n_chunks):
            if free[j]:
                out[j] = max(out[j], ms[j, i] / med)
    return out


@njit
def _fit_kept(yf: np.ndarray, e: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """NRMSE fit (%) per output of ``yf - e`` to ``yf`` (n, 2) on the samples where ``keep``."""
    out = np.empty(2)
    for i in range(2):
        m = 0
        mean = 0.0
        for k in range(yf.shape[0]):
            if keep[k]:
                mean += yf[k, i]
                m += 1
        mean /= max(m, 1)
        num = 0.0
        den = 0.0
        for k in range(yf.shape[0]):
            if keep[k]:
                num += e[k, i] * e[k, i]
                d = yf[k, i] - mean
                den += d * d
        if den == 0.0:
            out[i] = 100.0 if num == 0.0 else -math.inf
        else:
            out[i] = 100.0 * (1.0 - math.sqrt(num / den))
    return out


@njit
def _excitation_sums(uf: np.ndarray, yf: np.ndarray) -> np.ndarray:
    """``[uf0.uf0, uf1.uf1, uf0.uf1, yf0.yf0, yf1.yf1]`` of the columns of (n, 2) arrays."""
    out = np.zeros(5)
    for k in range(uf.shape[0]):
        a = uf[k, 0]
        b = uf[k, 1]
        c = yf[k, 0]
        d = yf[k, 1]
        out[0] += a * a
        out[1] += b * b
        out[2] += a * b
        out[3] += c * c
        out[4] += d * d
    return out


@njit
def _online_window(
    u: np.ndarray, y: np.ndarray, sos: np.ndarray
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Prepare the data of an on-line instance's window in one call.

    Returns ``(finite, c, uf, yf, sums)``: whether ``u`` and ``y`` (n, 2) hold finite numbers
    only, then :func:`_filter_window`'s ``uf``, ``yf``, their columns ``c`` (4, n) as
    :func:`_columns` gives them and :func:`_excitation_sums` of ``uf``, ``yf``: the same
    operations in the same order as those kernels called one after the other, so the same
    numbers to the last bit. Data that are not finite return empty arrays.
    """
    n = u.shape[0]
    finite = True
    for k in range(n):
        for i in range(2):
            if not (math.isfinite(u[k, i]) and math.isfinite(y[k, i])):
                finite = False
    if not finite:
        e = np.empty((0, 2))
        return False, np.empty((4, 0)), e, e, np.zeros(5)
    c, uf, yf = _filtered(u, y, sos)
    return True, c, uf, yf, _excitation_sums(uf, yf)


@njit
def _online_projection(
    c: np.ndarray,
    ts: float,
    q0: np.ndarray,
    qp: np.ndarray,
    qy: np.ndarray,
    a_p: float,
    a_y: float,
    current: np.ndarray,
    size: int,
    limit: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derive in one call what the fixed-rate on-line instance needs of a window's projection.

    Returns ``(w, r, e, ratio)``: :func:`_projected_given` of the columns ``c`` with the rows
    ``qp``, ``qy`` of ``a_p``, ``a_y``, its factor (:func:`_factor_of`), the residual of the
    model ``current`` (6,) with those rates (:func:`_residuals_of`) and that residual's chunk
    ratios with every chunk of ``size`` samples taking part (:func:`_chunk_ratios`): the same
    numbers as those kernels called one after the other. The factor is left out (shape (0, 6))
    when a ratio reaches ``limit``: the window then probably has segments to exclude, and its
    factor is that of another projection.
    """
    w = _projected_given(c, ts, q0, qp, qy, a_p, a_y)
    e = _residuals_of(w, current)
    ratio = _chunk_ratios(e, size, np.ones(c.shape[1] // size, np.bool_))
    peak = 0.0  # np.max of the ratios (>= 0), NaN if one is NaN
    for j in range(ratio.shape[0]):
        if math.isnan(ratio[j]):
            peak = ratio[j]
            break
        peak = max(peak, ratio[j])
    r = _factor_of(w) if not peak >= limit else np.empty((0, 6))
    return w, r, e, ratio


@njit
def _online_check(
    w: np.ndarray, params: np.ndarray, yf: np.ndarray, size: int, segments: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the evolved model's residual, chunk ratios and fit from the projection ``w``.

    Returns ``(e, ratio, fit)``: :func:`_residuals_of` of ``params`` (6,), :func:`_chunk_ratios`
    of ``e`` and :func:`_fit_kept`, with the excluded ``segments`` (S, 2) (inclusive ranges,
    ``0 <= k0 <= k1 < n``; S may be 0) left out as :func:`evoctl.ident.robust.find_transients`
    and :func:`evoctl.ident.robust.fit_of` leave them out: their chunks take no part in the
    ratios (ratio 0), their samples none in the fit. The same numbers as those calls.
    """
    n = w.shape[1]
    e = _residuals_of(w, params)
    n_chunks = n // size
    free = np.ones(n_chunks, np.bool_)
    keep = np.ones(n, np.bool_)
    for i in range(segments.shape[0]):
        k0 = segments[i, 0]
        k1 = segments[i, 1]
        for j in range(k0 // size, min(k1 // size, n_chunks - 1) + 1):
            free[j] = False
        for k in range(k0, k1 + 1):
            keep[k] = False
    ratio = _chunk_ratios(e, size, free)
    return e, ratio, _fit_kept(yf, e, keep)


@njit
def _immigrants(
    best: np.ndarray, step: np.ndarray, z: np.ndarray, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """Local immigrants (k, G): ``best + step * z`` clipped into ``[low, high]`` gene by gene.

    ``best``, ``step``, ``low``, ``high`` (G,), ``z`` (k, G) standard normal draws; the numbers
    of ``np.minimum(np.maximum(best + step * z, low), high)`` for finite inputs.
    """
    k, n_genes = z.shape
    out = np.empty((k, n_genes))
    for i in range(k):
        for g in range(n_genes):
            v = best[g] + step[g] * z[i, g]
            out[i, g] = min(max(v, low[g]), high[g])
    return out
