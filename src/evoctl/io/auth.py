"""Keys and message authentication of the network HIL link.

The link is authenticated the way MAVLink 2 signs its messages, with a proper MAC:

- one 32-byte pre-shared key, made by ``evoctl plant-server`` in a key file that only its owner
  can read (mode 0600) and given to clients out of band (the same file, copied);
- every datagram carries a tag, HMAC-SHA256 truncated to :data:`TAG_SIZE` bytes, checked with
  :func:`hmac.compare_digest` (constant time);
- a session starts with a nonce exchange; both ends then sign with a session key derived from
  the pre-shared key and both nonces, so a datagram of one session never verifies in another;
- within a session each sender numbers its datagrams 1, 2, 3, ... and the receiver accepts only
  a number above the last one it accepted (:class:`ReplayGuard`), and only if it is not older
  than a bound by its send time stamp.

The key itself never appears in a log or a message; errors name the file.

References
----------
MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html): 32-byte secret
key, time stamp, per-stream replay check, one-minute start-up tolerance; RFC 2104 (HMAC);
RFC 4303 section 3.4.3 (anti-replay: a strictly increasing sequence is the window of size 1).
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
from pathlib import Path

from evoctl.errors import ConfigError

__all__ = [
    "KEY_SIZE",
    "NONCE_SIZE",
    "TAG_SIZE",
    "ReplayGuard",
    "default_key_path",
    "derive_session_key",
    "load_key",
    "load_or_create_key",
    "make_tag",
    "new_nonce",
    "tag_ok",
]

KEY_SIZE = 32
"""Size of the pre-shared key and of the session keys (bytes)."""
TAG_SIZE = 16
"""Size of the authentication tag: HMAC-SHA256 truncated to 128 bits (bytes)."""
NONCE_SIZE = 16
"""Size of the session nonces (bytes)."""

_SESSION_LABEL = b"evoctl link v2 session"


def make_tag(key: bytes, data: bytes) -> bytes:
    """Return the tag of ``data``: the first :data:`TAG_SIZE` bytes of HMAC-SHA256(key, data)."""
    return hmac.digest(key, data, "sha256")[:TAG_SIZE]


def tag_ok(key: bytes, data: bytes, tag: bytes) -> bool:
    """Whether ``tag`` is the tag of ``data`` under ``key`` (constant-time comparison)."""
    return hmac.compare_digest(hmac.digest(key, data, "sha256")[:TAG_SIZE], tag)


def new_nonce() -> bytes:
    """Return a fresh random nonce of :data:`NONCE_SIZE` bytes from the OS's CSPRNG."""
    return secrets.token_bytes(NONCE_SIZE)


def derive_session_key(key: bytes, session: int, client_nonce: bytes, server_nonce: bytes) -> bytes:
    """Return the session key: HMAC-SHA256(key, label || session id (u64 LE) || both nonces).

    Both ends compute it after the nonce exchange; a fresh nonce at either end gives a fresh key.
    """
    msg = _SESSION_LABEL + session.to_bytes(8, "little") + client_nonce + server_nonce
    return hmac.digest(key, msg, "sha256")


class ReplayGuard:
    """Per-session receive check: strictly increasing sequence numbers and a bounded age.

    The age of a datagram is measured without synchronised clocks: ``offset = t_recv - t_sent``
    is the one-way delay plus the (constant) difference of the two clocks; the smallest offset
    seen so far is the reference, and ``age = offset - min_offset`` is how much longer this
    datagram took than the fastest one. A datagram delayed (or held and released) by more than
    ``max_age`` is stale. The first datagram of a session sets the reference.

    Parameters
    ----------
    max_age : float
        Largest accepted extra delay (s), > 0.
    """

    def __init__(self, max_age: float) -> None:
        if not (isinstance(max_age, int | float) and 0.0 < max_age < float("inf")):
            raise ConfigError(f"max_age must be a time > 0 (s), got {max_age!r}")
        self.max_age = float(max_age)
        self.last_seq = 0
        self._min_offset: float | None = None

    def check(self, seq: int, t_sent: float, t_recv: float) -> str | None:
        """Return why the datagram is refused (``"replay"`` or ``"stale"``), or None if it is not.

        Does not change the state: call :meth:`accept` once the datagram is taken.
        """
        if seq <= self.last_seq:
            return "replay"
        if self._min_offset is not None and (t_recv - t_sent) - self._min_offset > self.max_age:
            return "stale"
        return None

    def accept(self, seq: int, t_sent: float, t_recv: float) -> None:
        """Record an accepted datagram."""
        self.last_seq = seq
        offset = t_recv - t_sent
        if self._min_offset is None or offset < self._min_offset:
            self._min_offset = offset


# --- key files ---------------------------------------------------------------------------------


def default_key_path() -> Path:
    """Return the key file used without ``--key-file``: ``$XDG_CONFIG_HOME/evoctl/plant.key``.

    ``$XDG_CONFIG_HOME`` defaults to ``~/.config``.
    """
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "evoctl" / "plant.key"


def load_key(path: Path | None = None) -> bytes:
    """Read the 32-byte key from a key file (64 hex digits on one line).

    Parameters
    ----------
    path : Path, optional
        The key file; :func:`default_key_path` if None.

    Raises
    ------
    ConfigError
        If the file is missing, is not a regular file, can be read by its group or by others
        (the message gives the ``chmod`` that fixes it), or does not hold exactly one key.
    """
    path = default_key_path() if path is None else Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(
            f"no key file at {path}: start the plant server first (`evoctl plant-server "
            f"--key-file {path}` creates it) or pass --key-file with the server's key file"
        ) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the key file {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"key file {path} is not a regular file")
    if st.st_mode & 0o077:
        raise ConfigError(
            f"key file {path} can be read by other users (mode {stat.S_IMODE(st.st_mode):04o}); "
            f"refusing it: run `chmod 600 {path}` (and make a new key if others may have read it)"
        )
    try:
        text = path.read_text(encoding="ascii").strip()
        key = bytes.fromhex(text)
    except (OSError, UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_SIZE:
        raise ConfigError(f"key file {path} must hold one key of {2 * KEY_SIZE} hex digits")
    return key


def _create_key_file(path: Path) -> None:
    """Write a fresh key to ``path`` atomically, never readable by others, never overwriting."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    # Created 0600 from the start (no window in which others could read it), then linked into
    # place: os.link fails if the key file appeared meanwhile, so an existing key is never lost.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(secrets.token_bytes(KEY_SIZE).hex() + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.link(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def load_or_create_key(path: Path | None = None) -> tuple[bytes, Path, bool]:
    """Read the key file, making it first if it does not exist.

    Parameters
    ----------
    path : Path, optional
        The key file; :func:`default_key_path` if None.

    Returns
    -------
    key : bytes
        The 32-byte key.
    path : Path
        The key file.
    created : bool
        Whether the file was made now.

    Raises
    ------
    ConfigError
        As :func:`load_key`, or if the file cannot be made.
    """
    path = default_key_path() if path is None else Path(path)
    created = False
    if not path.exists():
        try:
            _create_key_file(path)
            created = True
        except FileExistsError:
            pass  # made by someone else meanwhile: use theirs
        except OSError as exc:
            raise ConfigError(f"cannot make the key file {path}: {exc.strerror}") from None
    return load_key(path), path, created
