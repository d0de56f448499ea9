"""An output-error least-squares fit of the linear model, independent of evoctl.ident.

For the tests only: it shares no code with the identifier (no band-pass, no projection, another
discretisation route). Per output ``angle = (k . u + c) / (s (s + a))`` with the initial angle
and rate as free parameters, ZOH-discretised by :func:`scipy.signal.cont2discrete`, simulated by
:func:`scipy.signal.lfilter`, fitted by :func:`scipy.optimize.least_squares` on the raw angles.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize
import scipy.signal

from evoctl.models.linear import LinearModel


def _simulate(k1: float, k2: float, c: float, a: float, x0: float, v0: float, u, ts: float):
    num, den, _ = scipy.signal.cont2discrete(([1.0], [1.0, a, 0.0]), ts, method="zoh")
    drive = k1 * u[:, 0] + k2 * u[:, 1] + c
    forced = scipy.signal.lfilter(np.ravel(num), den, drive)
    t = np.arange(u.shape[0]) * ts
    return forced + x0 + v0 * (-np.expm1(-a * t)) / a


def output_error_fit(u, y, ts: float, start: LinearModel) -> LinearModel:
    """Fit the six model values (and per output the trim and initial state) to ``y`` (N, 2).

    The output error is band-passed (0.3-5 Hz, 4th order Butterworth, zero phase) before it is
    squared, so that slow effects the linear model lacks (gravity and centrifugal terms away from
    hover) do not weigh in; the trim and initial state stay explicit parameters.
    """
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    sos = scipy.signal.butter(4, [0.3, 5.0], btype="bandpass", output="sos", fs=1.0 / ts)
    out = []
    for i, (k1, k2, a) in enumerate(
        ((start.k11, start.k12, start.a_p), (start.k21, start.k22, start.a_y))
    ):

        def residual(th, i=i):
            return scipy.signal.sosfiltfilt(sos, _simulate(*th, u, ts) - y[:, i])

        x = np.array([k1, k2, 0.0, a, y[0, i], 0.0])
        # The constant input is hidden by the hover voltages; start it where it balances them.
        x[2] = -(k1 * u[0, 0] + k2 * u[0, 1])
        res = scipy.optimize.least_squares(
            residual, x, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, max_nfev=4000
        )
        out.append(res.x)
    (k11, k12, _, a_p, _, _), (k21, k22, _, a_y, _, _) = out
    return LinearModel(k11, k12, k21, k22, a_p, a_y)
