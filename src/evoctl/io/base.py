"""The plant I/O seam: read the encoders, write the motor voltages, of any helicopter.

A :class:`PlantIO` is the one boundary between the control loop and a plant, whether the plant
is simulated in the same process (:class:`~evoctl.io.simulated.SimulatedIO`), a plant server
over UDP (:class:`~evoctl.io.network.NetworkIO`), or a recorded data file
(:class:`~evoctl.io.replay.ReplayIO`). It has four methods and a context manager::

    with SimulatedIO(plant, clock, ts=0.01) as io:   # open(): arm, first reading
        sample = io.read()                            # latest measurement
        io.write((12.5, -3.8))                        # motor voltages (V)
    # close(): motors at 0 V

States: ``closed -> open -> faulted``. ``faulted`` is latched: every read and write raises
:class:`~evoctl.errors.PlantIOError` until :meth:`PlantIO.close` and a new
:meth:`PlantIO.open` (the explicit operator reset; nothing re-arms by itself).

Every written command is validated here, once, for every implementation
(:class:`PlantIOBase`):

- a non-finite voltage is never passed on: the seam writes 0 V to both motors instead, latches
  ``faulted`` and raises :class:`~evoctl.errors.PlantIOError` (a NaN command means the caller is
  broken, and a broken controller must not keep flying the plant);
- a voltage beyond the amplifier limits (|V_p| <= 24 V, |V_y| <= 15 V) is clipped to the limit
  and counted in :attr:`PlantIOBase.clipped_writes`;
- a failure of the underlying transport (any :class:`~evoctl.errors.PlantIOError` from a hook)
  latches ``faulted`` after a best-effort 0 V write.

:func:`check_plant_io` exercises an implementation the way
:func:`~evoctl.plants.base.check_plant` does for plants.

References
----------
httpx ``BaseTransport`` (a one-method seam with a mock); Quanser HIL API (``hil_write_analog``,
watchdog expiration state 0 V); docs/safety.md, G5 and G12 (a NaN never reaches an
actuator; a lost link latches a safe state); docs/architecture.md, "Layers".
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError, PlantIOError
from evoctl.plants.heli2dof import V_P_MAX, V_Y_MAX

__all__ = [
    "VOLTAGE_LIMITS",
    "IOState",
    "PlantIO",
    "PlantIOBase",
    "PlantIOContractError",
    "Sample",
    "check_plant_io",
    "validate_command",
]

VOLTAGE_LIMITS = (V_P_MAX, V_Y_MAX)
"""Amplifier limits ``(|V_p|, |V_y|)`` (V) to which every written command is clipped."""


class Sample(NamedTuple):
    """One measurement of the helicopter as the control loop sees it.

    ``t`` is on the plant's own time base (0 when the plant was armed for a simulated or
    replayed plant, the server's time for a network plant), not necessarily the caller's clock.
    ``seq`` counts the plant's measurements: a new measurement has a larger ``seq``, and the
    same ``seq`` again means no new data has arrived since the last read.
    """

    t: float
    """Time of the measurement on the plant's time base (s)."""
    pitch: float
    """Measured pitch angle (rad, nose up positive)."""
    yaw: float
    """Measured yaw angle (rad)."""
    pitch_rate: float
    """Pitch rate estimate (rad/s)."""
    yaw_rate: float
    """Yaw rate estimate (rad/s)."""
    seq: int
    """Measurement sequence number, increasing by at least one per new measurement."""


class IOState(enum.Enum):
    """Life cycle of a plant I/O: ``CLOSED -> OPEN -> FAULTED`` (latched until close)."""

    CLOSED = "closed"
    OPEN = "open"
    FAULTED = "faulted"


@runtime_checkable
class PlantIO(Protocol):
    """The plant seam: what the control loop needs from any helicopter (SI units)."""

    @property
    def state(self) -> IOState:
        """Current state of the I/O."""
        ...

    def open(self) -> Sample:
        """Arm the plant (motors at 0 V) and return its first reading."""
        ...

    def read(self) -> Sample:
        """Return the latest measurement (the same ``seq`` again when nothing new arrived)."""
        ...

    def write(self, u: Sequence[float] | npt.NDArray[np.float64]) -> None:
        """Command the motor voltages ``u = [V_p, V_y]`` (V), shape (2,)."""
        ...

    def close(self) -> None:
        """Put 0 V on both motors and release the plant; idempotent."""
        ...

    def __enter__(self) -> PlantIO:
        """Open and return the I/O."""
        ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the I/O, whatever happened inside the block."""
        ...


def validate_command(u: Sequence[float] | npt.NDArray[np.float64]) -> tuple[float, float, bool]:
    """Check the shape of a command and clip it to the amplifier limits.

    Parameters
    ----------
    u : array_like, shape (2,)
        Motor voltages ``[V_p, V_y]`` (V).

    Returns
    -------
    v_pitch, v_yaw : float
        The voltages clipped to :data:`VOLTAGE_LIMITS` (V); NaN stays NaN for the caller to
        refuse.
    clipped : bool
        Whether a finite voltage was beyond its limit.

    Raises
    ------
    ConfigError
        If ``u`` does not hold exactly two numbers.
    """
    try:
        a, b = u  # exactly two; cheaper than unpacking a generator
        v_p, v_y = float(a), float(b)
    except (TypeError, ValueError):
        raise ConfigError(f"a command must be two voltages [V_p, V_y] (V), got {u!r}") from None
    lim_p, lim_y = VOLTAGE_LIMITS
    c_p = min(max(v_p, -lim_p), lim_p) if v_p == v_p else v_p
    c_y = min(max(v_y, -lim_y), lim_y) if v_y == v_y else v_y
    clipped = (c_p != v_p and math.isfinite(v_p)) or (c_y != v_y and math.isfinite(v_y))
    return c_p, c_y, clipped


class PlantIOBase(abc.ABC):
    """The state machine and command validation shared by every :class:`PlantIO`.

    Subclasses implement the private hooks ``_open() -> Sample``, ``_read() -> Sample``,
    ``_write(v_pitch, v_yaw)`` (always finite and within the limits) and ``_close()``; a hook
    reports a transport failure by raising :class:`~evoctl.errors.PlantIOError`.
    """

    def __init__(self) -> None:
        self._state = IOState.CLOSED
        self._fault: str | None = None
        self._clipped = 0

    @property
    def state(self) -> IOState:
        """Current state: closed, open, or faulted (latched until :meth:`close`)."""
        return self._state

    @property
    def fault(self) -> str | None:
        """Why the I/O faulted (None unless faulted)."""
        return self._fault

    @property
    def clipped_writes(self) -> int:
        """Commands clipped to the amplifier limits since :meth:`open`."""
        return self._clipped

    def _require_open(self, action: str) -> None:
        if self._state is IOState.OPEN:
            return
        if self._state is IOState.FAULTED:
            raise PlantIOError(
                f"cannot {action}: plant I/O is faulted ({self._fault}); close() and open() again"
            )
        raise PlantIOError(f"cannot {action}: plant I/O is closed; call open() first")

    def _latch(self, reason: str) -> None:
        """Latch the fault and put 0 V on the motors, best effort."""
        self._state = IOState.FAULTED
        self._fault = reason
        try:
            self._safe_stop()
        except Exception:  # noqa: BLE001 - the link is already broken; the fault is latched
            pass

    def open(self) -> Sample:
        """Arm the plant with 0 V on the motors and return the first reading.

        Raises
        ------
        PlantIOError
            If the I/O is already open or faulted (close it first), or the plant cannot be
            reached (the I/O is left closed).
        """
        if self._state is not IOState.CLOSED:
            raise PlantIOError(f"cannot open: plant I/O is {self._state.value}; close() it first")
        self._clipped = 0
        self._fault = None
        sample = self._open()
        self._state = IOState.OPEN
        return sample

    def read(self) -> Sample:
        """Return the latest measurement.

        Raises
        ------
        PlantIOError
            If the I/O is not open, or the plant cannot be read (the fault is then latched).
        """
        self._require_open("read")
        try:
            return self._read()
        except PlantIOError as exc:
            self._latch(str(exc))
            raise

    def write(self, u: Sequence[float] | npt.NDArray[np.float64]) -> None:
        """Command the motor voltages ``u = [V_p, V_y]`` (V), clipped to the amplifier limits.

        Raises
        ------
        ConfigError
            If ``u`` is not two numbers (nothing is written).
        PlantIOError
            If the I/O is not open; if a voltage is not finite (0 V is written instead and the
            fault latched); if the plant cannot be written (the fault is latched).
        """
        self._require_open("write")
        v_p, v_y, clipped = validate_command(u)
        if not (math.isfinite(v_p) and math.isfinite(v_y)):
            reason = f"non-finite command [{v_p!r}, {v_y!r}] V refused; 0 V written"
            self._latch(reason)
            raise PlantIOError(reason)
        if clipped:
            self._clipped += 1
        try:
            self._write(v_p, v_y)
        except PlantIOError as exc:
            self._latch(str(exc))
            raise

    def close(self) -> None:
        """Put 0 V on both motors and release the plant; a closed I/O stays closed."""
        if self._state is IOState.CLOSED:
            return
        try:
            self._close()
        finally:
            self._state = IOState.CLOSED

    def __enter__(self) -> PlantIOBase:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # Hooks for the implementations.
    @abc.abstractmethod
    def _open(self) -> Sample:
        """Arm the plant and return its first reading."""

    @abc.abstractmethod
    def _read(self) -> Sample:
        """Return the latest reading."""

    @abc.abstractmethod
    def _write(self, v_pitch: float, v_yaw: float) -> None:
        """Apply a validated, finite command within the limits (V)."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Zero the motors and release the plant."""

    def _safe_stop(self) -> None:
        """Put the plant in its safe state after a fault: 0 V (override to also disarm)."""
        self._write(0.0, 0.0)


class PlantIOContractError(AssertionError):
    """A plant I/O breaks the :class:`PlantIO` contract (raised by :func:`check_plant_io`)."""


def _fail(check: str, detail: str) -> PlantIOContractError:
    return PlantIOContractError(f"plant I/O contract: {check}: {detail}")


def _check_sample(s: object, check: str) -> Sample:
    if not isinstance(s, Sample):
        raise _fail(check, f"a reading must be a Sample, got {type(s).__name__}")
    if not all(isinstance(v, float) and math.isfinite(v) for v in s[:5]):
        raise _fail(check, f"a reading must hold five finite floats, got {s!r}")
    if not isinstance(s.seq, int) or s.seq < 0:
        raise _fail(check, f"seq must be an int >= 0, got {s.seq!r}")
    return s


def _expect_io_error(fn: Callable[[], object], check: str, what: str) -> None:
    try:
        fn()
    except PlantIOError:
        return
    raise _fail(check, f"{what} must raise PlantIOError")


def check_plant_io(
    io: PlantIO, *, advance: Callable[[], None] | None = None, n_reads: int = 20
) -> None:
    """Check that ``io`` keeps the :class:`PlantIO` contract; raise if not.

    The checks, in order: the protocol's members exist; a closed I/O refuses read and write;
    ``open`` returns a finite :class:`Sample` and opens; a second ``open`` is refused; over
    ``n_reads`` reads (with ``advance()`` between them, e.g. a simulated clock's tick) with
    in-range and over-range writes, ``t`` and ``seq`` never decrease and equal ``seq`` means
    an identical reading; the input array is not modified; a bad shape raises
    :class:`~evoctl.errors.ConfigError` and leaves the I/O open; a NaN command raises
    :class:`~evoctl.errors.PlantIOError` and latches ``faulted``, after which read and write
    are refused; ``close`` closes (twice is fine); a new ``open`` re-arms; the context manager
    opens and closes.

    Parameters
    ----------
    io : PlantIO
        The implementation under test, closed; it is left closed.
    advance : callable, optional
        Called between reads to let plant time pass (default: nothing).
    n_reads : int
        Number of read/write cycles.

    Raises
    ------
    PlantIOContractError
        Naming the first rule that is broken.

    References
    ----------
    Gymnasium ``check_env`` and :func:`evoctl.plants.base.check_plant` (the pattern).
    """
    tick = advance if advance is not None else (lambda: None)
    if not isinstance(io, PlantIO):
        missing = [
            name
            for name in ("state", "open", "read", "write", "close", "__enter__", "__exit__")
            if not hasattr(io, name)
        ]
        raise _fail("protocol", f"missing members {missing}")
    if io.state is not IOState.CLOSED:
        raise _fail("closed", f"the I/O must start closed, got {io.state}")
    _expect_io_error(io.read, "closed", "read() on a closed I/O")
    _expect_io_error(lambda: io.write((0.0, 0.0)), "closed", "write() on a closed I/O")

    first = _check_sample(io.open(), "open")
    if io.state is not IOState.OPEN:
        raise _fail("open", f"state after open must be OPEN, got {io.state}")
    _expect_io_error(io.open, "open", "open() on an open I/O")

    check = "read"
    last = first
    for k in range(n_reads):
        tick()
        s = _check_sample(io.read(), check)
        if s.seq < last.seq or s.t < last.t:
            raise _fail(check, f"seq and t must not decrease: {last!r} then {s!r}")
        if s.seq == last.seq and s != last:
            raise _fail(check, f"the same seq must give the same reading: {last!r} then {s!r}")
        last = s
        u = np.array([1e3, -1e3]) if k % 4 == 3 else np.array([2.0, -1.0])
        before = u.copy()
        io.write(u)
        if not np.array_equal(u, before):
            raise _fail("write", "write must not modify its input")
    try:
        io.write((1.0, 2.0, 3.0))
    except ConfigError:
        pass
    else:
        raise _fail("write", "a command of three voltages must raise ConfigError")
    if io.state is not IOState.OPEN:
        raise _fail("write", "a command of the wrong shape must leave the I/O open")

    check = "non-finite command"
    _expect_io_error(lambda: io.write((math.nan, 0.0)), check, "a NaN command")
    if io.state is not IOState.FAULTED:
        raise _fail(check, f"a NaN command must latch FAULTED, got {io.state}")
    _expect_io_error(io.read, check, "read() on a faulted I/O")
    _expect_io_error(lambda: io.write((0.0, 0.0)), check, "write() on a faulted I/O")
    _expect_io_error(io.open, check, "open() on a faulted I/O")

    check = "close"
    io.close()
    io.close()
    if io.state is not IOState.CLOSED:
        raise _fail(check, f"state after close must be CLOSED, got {io.state}")
    _check_sample(io.open(), "re-open")
    io.close()
    with io as entered:
        if entered.state is not IOState.OPEN:
            raise _fail("context manager", "the with block must see an open I/O")
    if io.state is not IOState.CLOSED:
        raise _fail("context manager", "leaving the with block must close the I/O")
