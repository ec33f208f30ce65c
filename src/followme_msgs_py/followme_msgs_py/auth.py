"""Authenticated FollowMe frames: the per-swarm key, signing and tag verification.

Tag (the codec's tag field, 20 bytes)::

    off size field
    0   4    epoch   uint32 little-endian, the sender's boot id: random and non-zero at every start
    4   16   mac     HMAC-SHA256(key, frame without these 16 bytes), first 16 bytes

The MAC covers the whole frame (envelope, payload, tag length and epoch), so a flipped bit
anywhere fails it.  Whether an authentic frame is *fresh* (epoch, sequence window, stamp age)
is decided by the receiver's :class:`followme_core.protocol.admission.Admission`.

Key file: one line ``followme-swarm-key-v1 <64 hex digits>``, mode 0600.  A key file that
anyone but its owner can read is refused (:class:`KeyFileError`).
"""
from __future__ import annotations

import hashlib
import hmac
import os
import pathlib
import secrets
import stat
import struct
from dataclasses import dataclass

from followme_core.messages import Message

from .codec import DecodeError, decode_frame, encode

KEY_BYTES = 32
MAC_BYTES = 16
EPOCH_BYTES = 4
TAG_BYTES = EPOCH_BYTES + MAC_BYTES
KEY_HEADER = "followme-swarm-key-v1"
_EPOCH = struct.Struct("<I")

# drop reasons of tag verification (Admission adds its own)
MALFORMED, UNSIGNED, BAD_TAG = "malformed", "unsigned", "bad_tag"
VERIFY_REASONS = (MALFORMED, UNSIGNED, BAD_TAG)


class KeyFileError(ValueError):
    """A key file that cannot be used (missing, malformed, or readable by others)."""


class Refused(ValueError):
    """A frame refused before it reaches a state machine; ``reason`` is one of :data:`VERIFY_REASONS`."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True, repr=False)
class SwarmKey:
    """A swarm's shared secret (32 bytes).  ``fingerprint``: 8 hex digits to compare keys by, safe to log."""

    secret: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.secret, bytes) or len(self.secret) != KEY_BYTES:
            raise KeyFileError(f"a swarm key is {KEY_BYTES} bytes")

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(b"followme-fingerprint" + self.secret).hexdigest()[:8]

    def __repr__(self) -> str:
        return f"SwarmKey({self.fingerprint})"


def ephemeral_key() -> SwarmKey:
    """A fresh random key (a simulated flight's own)."""
    return SwarmKey(secrets.token_bytes(KEY_BYTES))


def write_key(path: str | os.PathLike, key: SwarmKey | None = None, *, overwrite: bool = False) -> SwarmKey:
    """Write ``key`` (default: a new random one) to ``path`` with mode 0600; refuse to replace a
    file unless ``overwrite``.  The file is created 0600, never readable by others in between."""
    key = key or ephemeral_key()
    p = pathlib.Path(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(p, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(f"key file {p} already exists (refusing to replace a swarm key)") from None
    except OSError as exc:
        raise KeyFileError(f"cannot write key file {p}: {exc.strerror}") from None
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(f"{KEY_HEADER} {key.secret.hex()}\n")
    return key


def load_key(path: str | os.PathLike) -> SwarmKey:
    """Read a key file; :class:`KeyFileError` if it is missing, malformed, or group/other readable."""
    p = pathlib.Path(path)
    try:
        fd = os.open(p, os.O_RDONLY)
    except OSError as exc:
        raise KeyFileError(f"cannot read key file {p}: {exc.strerror}") from None
    with os.fdopen(fd) as f:
        mode = os.fstat(f.fileno()).st_mode
        if not stat.S_ISREG(mode):
            raise KeyFileError(f"key file {p} is not a regular file")
        if mode & 0o077:
            raise KeyFileError(f"key file {p} is readable by others (mode {stat.S_IMODE(mode):04o}): chmod 600 {p}")
        try:
            text = f.read(4096)
        except UnicodeDecodeError:
            text = ""
    parts = text.split()
    if len(parts) != 2 or parts[0] != KEY_HEADER:
        raise KeyFileError(f"key file {p} is not a followme swarm key (make one: followme keys new FILE)")
    try:
        secret = bytes.fromhex(parts[1])
    except ValueError:
        secret = b""
    if len(secret) != KEY_BYTES:
        raise KeyFileError(f"key file {p}: the key must be {2 * KEY_BYTES} hex digits")
    return SwarmKey(secret)


def link_key(key_file: str, insecure: bool) -> SwarmKey | None:
    """The key a node's ``key_file`` / ``insecure`` parameters give: None when insecure; a
    :class:`KeyFileError` when there is neither (a node never runs unauthenticated by accident)."""
    if insecure:
        return None
    if not key_file:
        raise KeyFileError("no swarm key: set key_file:=FILE (followme keys new FILE) or insecure:=true")
    return load_key(key_file)


def new_epoch() -> int:
    """A boot id: random, non-zero uint32."""
    return secrets.randbelow(0xFFFFFFFF) + 1


def _mac(secret: bytes, body: bytes) -> bytes:
    return hmac.digest(secret, body, "sha256")[:MAC_BYTES]  # one-shot C path (hmac.new costs 2 µs more)


class Signer:
    """Encodes a sender's messages with their tag.  ``epoch``: this sender's boot id (default: new)."""

    def __init__(self, key: SwarmKey, epoch: int | None = None) -> None:
        self._secret = key.secret
        self.epoch = new_epoch() if epoch is None else int(epoch)
        if not 0 < self.epoch <= 0xFFFFFFFF:
            raise ValueError(f"epoch {self.epoch} is not a non-zero uint32")
        self._placeholder = _EPOCH.pack(self.epoch) + bytes(MAC_BYTES)

    def encode(self, msg: Message) -> bytes:
        body = encode(msg, self._placeholder)[:-MAC_BYTES]
        return body + _mac(self._secret, body)


@dataclass(frozen=True)
class Opened:
    """An authentic (or, without a key, merely well-formed) frame: the message and its sender's epoch
    (None when the frame was not verified)."""

    msg: Message
    epoch: int | None


class Verifier:
    """Decodes frames and checks their tag.  ``key=None``: insecure, frames are only decoded.

    :meth:`open` raises :class:`Refused`; ``counters`` counts each refusal by reason.  The last
    ``cache`` frames opened are remembered: the same broadcast reaching many receivers on one
    node is verified once (a pure function of the bytes)."""

    def __init__(self, key: SwarmKey | None, cache: int = 8) -> None:
        self.key = key
        self._secret = key.secret if key is not None else None
        self.counters: dict[str, int] = dict.fromkeys(VERIFY_REASONS, 0)
        self._cache: dict[bytes, Opened] = {}
        self._size = cache

    @property
    def secure(self) -> bool:
        return self._secret is not None

    def open(self, frame: bytes) -> Opened:
        """The message of an authentic frame; :class:`Refused` (and a count) for any other."""
        got = self._cache.get(frame)
        if got is not None:
            return got
        try:
            got = self._open(frame)
        except Refused as exc:
            self.counters[exc.reason] += 1
            raise
        if self._size:
            if len(self._cache) >= self._size:
                self._cache.pop(next(iter(self._cache)))
            self._cache[bytes(frame)] = got
        return got

    def _open(self, frame: bytes) -> Opened:
        try:
            msg, tag = decode_frame(frame)
        except DecodeError as exc:
            raise Refused(MALFORMED, exc.reason) from None
        if self._secret is None:
            return Opened(msg, None)
        if not tag:
            raise Refused(UNSIGNED)
        if len(tag) != TAG_BYTES:
            raise Refused(BAD_TAG, f"tag of {len(tag)} bytes, expected {TAG_BYTES}")
        body = bytes(frame[:-MAC_BYTES])
        if not hmac.compare_digest(_mac(self._secret, body), bytes(tag[EPOCH_BYTES:])):
            raise Refused(BAD_TAG, "MAC does not verify")
        return Opened(msg, _EPOCH.unpack_from(tag)[0])

    def refuse(self, reason: str) -> None:
        """Count a frame refused before it could be opened (e.g. not even a carrier)."""
        self.counters[reason] += 1
