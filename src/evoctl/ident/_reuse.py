"""What the on-line identification keeps from one window to the next: the data-free basis parts.

The loop's windows slide over the data but keep their length, filter and sampling period, so
the nuisance basis of :mod:`evoctl.ident.criterion` is the same for all of them. Two of its
parts cost O(N K^2) and depend only on that basis, not on the data:

- the extension for excluded segments (:func:`evoctl.ident.criterion.excluded_basis`), whose
  segments lie on the window's grid of half-second chunks, so that a transient seen by several
  windows in a row often gives the same segments again (in a fast-mode ``paper`` run, 174 of
  214 exclusions repeat an earlier set);
- the rate-dependent rows for given damping rates (:func:`evoctl.ident._kernels._rates`),
  which the fixed-rate structure asks for with the same rates in every window, up to three
  times per window (the running model's residual, the window factor, the evolved model's
  residual).

Both are kept here, keyed by exactly what they are computed from, and handed out as the very
arrays a new computation would give (the same operations on the same inputs): reuse changes
no result, only the time. The stores are bounded (least recently used entries go first).

None of it depends on the data, only on the configuration (filter, period, length, the fixed
damping rates) and the segments, so one store serves every loop of a process with that
configuration (:func:`shared`): the runs of a campaign that a worker process runs one after
the other see their transients at the same places of the scenario, and a run after the first
computes few segment bases of its own (in fast-mode ``paper`` runs of other seeds after one
of seed 1, 0 to 4 of the about 33 sets per run were new).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from evoctl.ident import _kernels
from evoctl.ident.criterion import NuisanceBasis, Window, excluded_basis

FloatArray = npt.NDArray[np.float64]

Segments = tuple[tuple[int, int], ...]

MAX_EXCLUSIONS = 64
"""Excluded-segment bases kept per configuration (each (m, N) floats: 0.2-0.4 MB for N =
1000; a fast-mode ``paper`` run uses about 33 sets)."""
MAX_RATES = 128
"""Rate-dependent row pairs kept per configuration (each 2 (n_starts, N) floats)."""
MAX_CONFIGURATIONS = 2
"""Configurations (filter, period, length) whose stores :func:`shared` keeps."""


def _put(store: OrderedDict[Any, Any], key: object, value: object, limit: int) -> None:
    store[key] = value
    if len(store) > limit:
        store.popitem(last=False)


class BasisReuse:
    """The reusable basis parts for windows that share ``basis`` (one length, filter, Ts).

    Parameters
    ----------
    basis : NuisanceBasis
        The windows' shared basis (:func:`evoctl.ident.criterion.nuisance_basis`), without
        exclusions.
    """

    def __init__(self, basis: NuisanceBasis) -> None:
        self.basis = basis
        # Loops on several threads may share a store: each look-up and insertion holds the
        # lock, a computation does not (two threads may compute the same arrays; either is kept).
        self._lock = threading.Lock()
        self._excluded: OrderedDict[Segments, NuisanceBasis] = OrderedDict()
        self._rates: OrderedDict[tuple[Segments, float, float], tuple[FloatArray, FloatArray]] = (
            OrderedDict()
        )

    def exclude(self, window: Window, segments: Sequence[tuple[int, int]]) -> Window:
        """``exclude_segments(window, segments)`` for a window on this basis (valid segments)."""
        key = tuple((int(a), int(b)) for a, b in segments)
        if not key:
            return window
        with self._lock:
            got = self._excluded.get(key)
            if got is not None:
                self._excluded.move_to_end(key)
        if got is None:
            seg = np.array(key, dtype=np.int64).reshape(-1, 2)
            got = excluded_basis(window.sos, self.basis, seg)
            with self._lock:
                _put(self._excluded, key, got, MAX_EXCLUSIONS)
        return window._replace(basis=got)

    def rates(
        self, window: Window, segments: Sequence[tuple[int, int]], a_p: float, a_y: float
    ) -> tuple[FloatArray, FloatArray]:
        """:func:`_kernels._rates` of ``window``'s basis (this basis with ``segments`` excluded).

        The caller must not write into the arrays returned.
        """
        segs = tuple((int(a), int(b)) for a, b in segments) if segments else ()
        key = (segs, float(a_p), float(a_y))
        with self._lock:
            got = self._rates.get(key)
            if got is not None:
                self._rates.move_to_end(key)
        if got is None:
            b = window.basis
            got = _kernels._rates(key[1], key[2], window.ts, b.q0, b.h, b.starts)
            with self._lock:
                _put(self._rates, key, got, MAX_RATES)
        return got


_SHARED: OrderedDict[tuple[bytes, float, int], BasisReuse] = OrderedDict()
_SHARED_LOCK = threading.Lock()


def shared(sos: FloatArray, ts: float, n: int) -> BasisReuse:
    """Return the process's store for windows of ``n`` samples at ``ts`` (s) filtered by ``sos``.

    Its basis is :func:`_kernels._fixed_basis` of exactly these (the basis that
    :func:`evoctl.ident.criterion.prepare_window` computes for them), made on the first call.
    """
    key = (sos.tobytes(), float(ts), int(n))
    with _SHARED_LOCK:
        got = _SHARED.get(key)
        if got is not None:
            _SHARED.move_to_end(key)
            return got
    made = BasisReuse(NuisanceBasis(*_kernels._fixed_basis(sos, float(ts), int(n))))
    with _SHARED_LOCK:
        got = _SHARED.setdefault(key, made)
        _SHARED.move_to_end(key)
        if len(_SHARED) > MAX_CONFIGURATIONS:
            _SHARED.popitem(last=False)
    return got


__all__ = ["MAX_CONFIGURATIONS", "MAX_EXCLUSIONS", "MAX_RATES", "BasisReuse", "shared"]
