"""Digital Butterworth band-pass design in second-order sections, in numpy.

The same steps, in the same floating-point order, as ``scipy.signal.butter(N, [f1, f2],
btype="bandpass", output="sos", fs=fs)``: the analog prototype's poles on the unit circle, the
low-pass to band-pass transformation around the pre-warped edges, the bilinear transform, and the
pairing of each pole pair with its nearest zeros, the pole pair nearest the unit circle last
(scipy's ``zpk2sos`` with ``pairing="nearest"``). The tests compare the sections with scipy's bit
for bit. It exists so that the identification loop, which needs only these sections, does not
import scipy.signal (more than a second of start-up for every run).

References
----------
Oppenheim and Schafer, *Discrete-Time Signal Processing* (3rd ed., 2010), section 7.3 (bilinear
transformation) and 7.2 (Butterworth prototype).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["butter_bandpass_sos"]

_TOL = 100 * np.finfo(np.float64).eps


def butter_bandpass_sos(
    order: int, low_hz: float, high_hz: float, fs: float
) -> NDArray[np.float64]:
    """Second-order sections of a digital Butterworth band-pass, shape (order, 6).

    Parameters
    ----------
    order : int
        Prototype order N >= 1 (the band-pass has 2N poles).
    low_hz, high_hz : float
        -3 dB edges (Hz), ``0 < low_hz < high_hz < fs / 2``.
    fs : float
        Sampling frequency (Hz).

    Returns
    -------
    numpy.ndarray, shape (order, 6), float64
        Rows ``[b0, b1, b2, 1, a1, a2]``, the gain in the first row.
    """
    wn = np.asarray([low_hz, high_hz], dtype=np.float64) / (float(fs) / 2)
    # analog prototype: N poles on the unit circle, the middle one exactly -1 for odd N
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))
    # pre-warp the edges for the bilinear transform at the normalised rate 2
    warped = 2 * 2.0 * np.tan(np.pi * wn / 2.0)
    bw = float(warped[1] - warped[0])
    wo = float(np.sqrt(warped[0] * warped[1]))
    # low-pass to band-pass: each pole splits into two; N zeros at s = 0, N at infinity
    p_lp = (p * bw / 2).astype(np.complex128)
    p_bp = np.concatenate((p_lp + np.sqrt(p_lp**2 - wo**2), p_lp - np.sqrt(p_lp**2 - wo**2)))
    z_bp = np.zeros(order, dtype=np.complex128)
    k_bp = 1.0 * bw**order
    # bilinear transform (fs2 = 2 * 2.0): the zeros at infinity go to z = -1
    fs2 = 2.0 * 2.0
    z_z = np.concatenate(((fs2 + z_bp) / (fs2 - z_bp), -np.ones(order)))
    p_z = (fs2 + p_bp) / (fs2 - p_bp)
    k_z = k_bp * np.real(np.prod(fs2 - z_bp) / np.prod(fs2 - p_bp))
    return _zpk2sos_nearest(z_z, p_z, float(k_z))


def _cplxreal(z: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.float64]]:
    """One of each conjugate pair (imaginary part > 0, pair averaged) and the real values."""
    z = z[np.lexsort((abs(z.imag), z.real))]
    real = abs(z.imag) <= _TOL * abs(z)
    zr = z[real].real
    if len(zr) == len(z):
        return np.array([], dtype=np.complex128), zr
    z = z[~real]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    if len(zp) != len(zn):
        raise ValueError("a complex value has no conjugate")
    same_real = np.diff(zp.real) <= _TOL * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    for start, stop in zip(np.nonzero(diffs > 0)[0], np.nonzero(diffs < 0)[0] + 1, strict=True):
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    return (zp + zn.conj()) / 2, zr


def _nearest(fro: NDArray[np.complex128], to: complex, which: str) -> int:
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return int(order[0])
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return int(order[np.nonzero(mask)[0][0]])


def _section(z: list[complex], p: list[complex]) -> NDArray[np.float64]:
    sos = np.zeros(6)
    b = np.poly(z) if z else np.ones(1)
    a = np.poly(p)
    sos[3 - len(b) : 3] = np.real(b)
    sos[6 - len(a) : 6] = np.real(a)
    return sos


def _zpk2sos_nearest(z: NDArray[Any], p: NDArray[Any], k: float) -> NDArray[np.float64]:
    """Pair poles with zeros into sections, as scipy's ``zpk2sos(pairing="nearest")``.

    Here len(z) == len(p), even (a band-pass: N zeros at +1, N at -1, 2N poles).
    """
    n_sections = len(p) // 2
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):  # the pole nearest the unit circle goes last
        i1 = int(np.argmin(np.abs(1 - np.abs(p))))
        p1 = p[i1]
        p = np.delete(p, i1)
        if np.isreal(p1) and np.isreal(p).sum() == 0:  # the last real pole
            j = _nearest(z, p1, "real")
            z1 = z[j]
            z = np.delete(z, j)
            sos[si] = _section([z1, 0], [p1, 0])
        elif (
            len(p) + 1 == len(z)
            and not np.isreal(p1)
            and np.isreal(p).sum() == 1
            and np.isreal(z).sum() == 1
        ):  # one real pole and one real zero left: this pair takes a complex zero
            j = _nearest(z, p1, "complex")
            z1 = z[j]
            z = np.delete(z, j)
            sos[si] = _section([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                real_idx = np.flatnonzero(np.isreal(p))
                i2 = real_idx[int(np.argmin(np.abs(1 - np.abs(p[real_idx]))))]
                p2 = p[i2]
                p = np.delete(p, i2)
            else:
                p2 = p1.conj()
            j = _nearest(z, p1, "any")
            z1 = z[j]
            z = np.delete(z, j)
            if not np.isreal(z1):
                sos[si] = _section([z1, z1.conj()], [p1, p2])
            else:
                j = _nearest(z, p1, "real")
                z2 = z[j]
                z = np.delete(z, j)
                sos[si] = _section([z1, z2], [p1, p2])
    sos[0][:3] *= k
    return sos
