"""Uniform mid-tread quantizer Q_{V0,P} (eq. 4) and the bit-packed index codec.

Public API
----------
``quantize_index(m, v0, levels)``  index s in {-P0..P0} of a scalar m
``dequantize(s, v0, levels)``      value 2 s V0 / P of an index
``quantize(m, v0, levels)``        Q_{V0,P}[m] = dequantize(quantize_index(m))
``IndexCodec(levels)``             encode/decode an index pair to/from bytes
``RawCodec()``                     two float64 (the naive, unquantized baseline)
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from usvfleet.errors import InvalidInputError


REQUEST_ALL = -1
"""Target of a request addressed to every receiver (:meth:`IndexCodec.encode_request`)."""


class CodecError(InvalidInputError):
    """A payload that is not a valid encoding (wrong length, padding, range)."""


def quantize_index(m: float, v0: float, levels: int) -> int:
    """Index s of the quantization interval that contains ``m``.

    Parameters
    ----------
    m : float
        Value to quantize (here a velocity component, m/s).
    v0 : float
        Quantization range V0 (> 0): inputs outside [-V0, V0] saturate.
    levels : int
        Number of levels P = 2 P0 + 1 (odd).

    Returns
    -------
    int
        s in {-P0, ..., P0} with (2s-1)V0/P < m <= (2s+1)V0/P for s >= 1,
        s = 0 on [-V0/P, V0/P], and Q[m] = -Q[-m] for m < -V0/P.
    """
    p0 = (levels - 1) // 2
    half = v0 / levels  # V0/P, half an interval
    if -half <= m <= half:
        return 0
    if math.isnan(m):
        raise ValueError("cannot quantize NaN")
    a = abs(m)
    if a >= v0:  # saturation (and +-inf)
        return p0 if m > 0 else -p0
    # first guess from the interval arithmetic, then settle on the exact edges of (4)
    s = min(p0, max(1, math.ceil((a / half - 1.0) / 2.0)))
    # edges evaluated exactly as written in (4): (2s -+ 1) V0 / P
    while s > 1 and a <= (2 * s - 1) * v0 / levels:
        s -= 1
    while a > (2 * s + 1) * v0 / levels and s < p0:
        s += 1
    s = min(s, p0)
    return s if m > 0 else -s


def dequantize(s: int, v0: float, levels: int) -> float:
    """Quantized value 2 s V0 / P of index ``s`` (m/s)."""
    return 2.0 * s * v0 / levels


def quantize(m: float, v0: float, levels: int) -> float:
    """Q_{V0,P}[m] of eq. (4), with saturation outside [-V0, V0]."""
    return dequantize(quantize_index(m, v0, levels), v0, levels)


def index_bits(levels: int) -> int:
    """Information bits per index: ceil(log2 P) (5 for P = 31; at least 1)."""
    return max(1, (levels - 1).bit_length())


class _Validating:
    """``is_valid`` for any codec whose ``decode`` raises :class:`CodecError`."""

    def is_valid(self, payload: bytes) -> bool:
        """True if ``payload`` decodes (used by the link emulator to classify corruption)."""
        try:
            self.decode(payload)  # type: ignore[attr-defined]
        except CodecError:
            return False
        return True


@dataclass(frozen=True)
class IndexCodec(_Validating):
    """Bit-packed pair of quantizer indices (x then y, most significant first).

    Each index s is sent as the unsigned integer s + P0 in ``index_bits(P)`` bits;
    the pair is padded with zero bits to whole bytes (2 bytes for P = 31). Only
    the information bits are charged by the link emulator (``info_bits``).
    """

    levels: int
    bits: int = field(init=False)
    nbytes: int = field(init=False)

    def __post_init__(self) -> None:
        if self.levels < 1 or self.levels % 2 != 1:
            raise ValueError(f"levels must be odd and >= 1, got {self.levels}")
        b = index_bits(self.levels)
        object.__setattr__(self, "bits", b)
        object.__setattr__(self, "nbytes", (2 * b + 7) // 8)

    @property
    def info_bits(self) -> int:
        """Information bits per message (10 for P = 31)."""
        return 2 * self.bits

    @property
    def p0(self) -> int:
        return (self.levels - 1) // 2

    def encode(self, sx: int, sy: int) -> bytes:
        """Pack an index pair; raises :class:`CodecError` if an index is out of range."""
        p0 = self.p0
        for name, s in (("x", sx), ("y", sy)):
            if not isinstance(s, int) or isinstance(s, bool) or not -p0 <= s <= p0:
                raise CodecError(f"index {name} = {s!r} outside [-{p0}, {p0}]")
        word = ((sx + p0) << self.bits) | (sy + p0)
        pad = 8 * self.nbytes - 2 * self.bits
        return (word << pad).to_bytes(self.nbytes, "big")

    def decode(self, payload: bytes) -> tuple[int, int]:
        """Unpack an index pair; raises :class:`CodecError` on a malformed payload."""
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise CodecError(f"payload must be bytes, got {type(payload).__name__}")
        if len(payload) != self.nbytes:
            raise CodecError(f"payload has {len(payload)} bytes, expected {self.nbytes}")
        word = int.from_bytes(payload, "big")
        pad = 8 * self.nbytes - 2 * self.bits
        if word & ((1 << pad) - 1):
            raise CodecError("non-zero padding bits")
        word >>= pad
        mask = (1 << self.bits) - 1
        ux, uy = (word >> self.bits) & mask, word & mask
        if ux >= self.levels or uy >= self.levels:
            raise CodecError(f"index word ({ux}, {uy}) outside [0, {self.levels - 1}]")
        return ux - self.p0, uy - self.p0

    # -------------------------------------------------- requests (spare words of the index pair)
    # 2 index_bits(P) bits hold (2^b)^2 words, of which only P^2 are index pairs: the others
    # (63 for P = 31) never occur in an index message, so they can carry a short control message
    # of the same width. A *request* asks one neighbour to sample and broadcast at once
    # (``self-triggered-lt`` rule 5); the last spare word is addressed to every receiver and stands
    # in for the ids that do not fit.

    @property
    def spare_words(self) -> int:
        """Words of the index pair's width that are not index pairs ((2^b)^2 - P^2; 63 for P = 31)."""
        return (1 << (2 * self.bits)) - self.levels ** 2

    def _spare(self, rank: int) -> tuple[int, int]:
        """The ``rank``-th spare word as ``(ux, uy)``: first ux >= P (any uy), then ux < P, uy >= P."""
        width = 1 << self.bits
        high = (width - self.levels) * width
        if rank < high:
            return self.levels + rank // width, rank % width
        rank -= high
        return rank // (width - self.levels), self.levels + rank % (width - self.levels)

    def _spare_rank(self, ux: int, uy: int) -> int:
        width = 1 << self.bits
        if ux >= self.levels:
            return (ux - self.levels) * width + uy
        return (width - self.levels) * width + ux * (width - self.levels) + (uy - self.levels)

    def encode_request(self, target: int) -> bytes:
        """A request addressed to vessel ``target`` (>= 1), or to every receiver (``REQUEST_ALL``)."""
        if not isinstance(target, int) or isinstance(target, bool) or (target < 1 and target != REQUEST_ALL):
            raise CodecError(f"request target {target!r} must be a vessel id >= 1")
        last = self.spare_words - 1
        rank = last if target == REQUEST_ALL or target - 1 >= last else target - 1
        ux, uy = self._spare(rank)
        pad = 8 * self.nbytes - 2 * self.bits
        return ((((ux << self.bits) | uy)) << pad).to_bytes(self.nbytes, "big")

    def decode_request(self, payload: bytes) -> int | None:
        """The target of a request (a vessel id, or ``REQUEST_ALL``), or None if ``payload`` is none."""
        if not isinstance(payload, (bytes, bytearray, memoryview)) or len(payload) != self.nbytes:
            return None
        word = int.from_bytes(payload, "big")
        pad = 8 * self.nbytes - 2 * self.bits
        if word & ((1 << pad) - 1):
            return None
        word >>= pad
        mask = (1 << self.bits) - 1
        ux, uy = (word >> self.bits) & mask, word & mask
        if ux < self.levels and uy < self.levels:
            return None  # an index pair
        rank = self._spare_rank(ux, uy)
        return REQUEST_ALL if rank == self.spare_words - 1 else rank + 1



_RAW = struct.Struct("<dd")


@dataclass(frozen=True)
class RawCodec(_Validating):
    """Two little-endian float64 velocity components (128 bits): the naive baseline."""

    info_bits: int = 128
    nbytes: int = 16

    def encode(self, vx: float, vy: float) -> bytes:
        return _RAW.pack(vx, vy)

    def decode(self, payload: bytes) -> tuple[float, float]:
        if not isinstance(payload, (bytes, bytearray, memoryview)) or len(payload) != self.nbytes:
            raise CodecError(f"raw payload must be {self.nbytes} bytes")
        vx, vy = _RAW.unpack(payload)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise CodecError("raw payload is not finite")
        return vx, vy

