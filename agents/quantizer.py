"""Uniform mid-tread quantizer Q_{V0,P} (eq. 4) and the bit-packed index codec.

Public API
----------
``quantize_index(m, v0, levels)``  index s in {-P0..P0} of a scalar m
``dequantize(s, v0, levels)``      value 2 s V0 / P of an index
``quantize(m, v0, levels)``        Q_{V0,P}[m] = dequantize(quantize_index(m))
``IndexCodec(levels)``             encode/decode an index pair to/from bytes
``ChangeCodec(levels)``            index changes: 1, 3 or 2 ceil(log2 P) bits per message
``ChangeEncoder``, ``ChangeDecoder`` the sender's and one receiver's state of the change code
``RawCodec()``                     two float64 (the naive, unquantized baseline)

Every codec tells the information bits of one of its payloads (``info_bits_of``):
constant for the index pair and raw floats, 1, 3 or 10 (P = 31) for the change code.

The change code (``[communication] coding = "change"``)
-------------------------------------------------------
A vessel's index pair changes slowly: on the paper fleet a third of the
self-triggered messages repeat it and another third move it by one level. The
change code sends, per message,

* 1 bit, "pair unchanged"; the bit is the parity of s_x + s_y, so that a
  receiver whose held pair has the wrong parity knows it missed a change
  (every lost change of one level on one axis flips it);
* 3 bits, a change of at most one level on each axis (the 8 non-zero cases);
* ``2 index_bits(P)`` bits, the full pair, as the number
  (s_x + P0) P + (s_y + P0) < P^2. The ``2^(2 b) - P^2`` larger words (63 for
  P = 31) are spare: :meth:`ChangeCodec.word_pair` is the one place that maps a
  full word to a pair, and it rejects them (:class:`SpareWordError`); they carry
  the requests of ``self-triggered-lt`` (:meth:`ChangeCodec.encode_request`).

The message length tells the kind (a radio frame knows its length): a payload is
the information bits, most significant first, then one end bit ``1``, then zero
bits to a whole byte, so its information bits are the position of its last set
bit. The end bit and the padding are framing, never charged and never
corrupted by the link emulator (it flips only the first ``info_bits`` bits).

A lost change corrupts every later one, so the code resynchronises
(:class:`ChangeEncoder`, :class:`ChangeDecoder`): the sender sends the full
pair at its first message, when a change exceeds one level, when its last full
pair is ``full_interval_s`` old, and when its strategy asks for one (the
loss-tolerant rules); a receiver marks a sender *unsynchronised* when the
parity of an unchanged message disagrees with its held pair, when a change
would leave the quantizer range, or when the sender was silent longer than its
guaranteed interval (a message was lost), and then ignores changes until the
next full pair. A vessel that found a sender unsynchronised sends only full
pairs for a while (``communication.change_fallback_s``, in
:class:`usvfleet.agents.vessel.VesselAgent`): on a lossy channel the code
becomes the index code, on an ideal one it never does. Why these rules, and
what they cost and buy, is measured in the README ("Message coding").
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


def _request_rank(target: int, spare_words: int) -> int:
    """The rank among the spare words of a request to ``target``: id - 1, the last one for everyone."""
    if not isinstance(target, int) or isinstance(target, bool) or (target < 1 and target != REQUEST_ALL):
        raise CodecError(f"request target {target!r} must be a vessel id >= 1")
    last = spare_words - 1
    return last if target == REQUEST_ALL or target - 1 >= last else target - 1


class SpareWordError(CodecError):
    """A full-width change-code word >= P^2: not an index pair (the spare codewords, see module doc)."""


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

    def info_bits_of(self, payload: bytes) -> int:
        """Information bits of ``payload``: always :attr:`info_bits`."""
        return self.info_bits

    def encode(self, sx: int, sy: int) -> bytes:
        """Pack an index pair; raises :class:`CodecError` if an index is out of range."""
        p0 = self.p0
        _check_pair(sx, sy, p0)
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
        ux, uy = self._spare(_request_rank(target, self.spare_words))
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


def _check_pair(sx: int, sy: int, p0: int) -> None:
    for name, s in (("x", sx), ("y", sy)):
        if not isinstance(s, int) or isinstance(s, bool) or not -p0 <= s <= p0:
            raise CodecError(f"index {name} = {s!r} outside [-{p0}, {p0}]")


CHANGE_STEPS: tuple[tuple[int, int], ...] = tuple(
    (dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0))
"""The changes of at most one level per axis, in the order of their 3-bit codes."""

SAME_BITS = 1
STEP_BITS = 3


@dataclass(frozen=True)
class ChangeCodec(_Validating):
    """Stateless part of the change code (module docstring): framing, the three kinds, the full word.

    :meth:`parse` returns ``("same", parity, 0)``, ``("step", dx, dy)`` or
    ``("full", sx, sy)``; :class:`ChangeDecoder` applies them to a held pair.
    """

    levels: int
    full_bits: int = field(init=False)

    def __post_init__(self) -> None:
        if self.levels < 1 or self.levels % 2 != 1:
            raise ValueError(f"levels must be odd and >= 1, got {self.levels}")
        object.__setattr__(self, "full_bits", 2 * index_bits(self.levels))

    @property
    def p0(self) -> int:
        return (self.levels - 1) // 2

    @property
    def info_bits(self) -> int:
        """The longest message (the full pair): 10 bits for P = 31."""
        return self.full_bits

    # ----------------------------------------------------------- framing
    @staticmethod
    def _frame(word: int, nbits: int) -> bytes:
        """``nbits`` information bits, the end bit 1, zero padding to whole bytes."""
        nbytes = (nbits + 8) // 8
        return (((word << 1) | 1) << (8 * nbytes - nbits - 1)).to_bytes(nbytes, "big")

    def _unframe(self, payload: bytes) -> tuple[int, int]:
        """``(word, nbits)`` of a framed payload; raises :class:`CodecError` if it is not one."""
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise CodecError(f"payload must be bytes, got {type(payload).__name__}")
        data = bytes(payload)
        if not data or data[-1] == 0:
            raise CodecError("change-code payload without an end bit in its last byte")
        value = int.from_bytes(data, "big")
        pad = (value & -value).bit_length() - 1  # zero bits after the end bit
        nbits = 8 * len(data) - pad - 1
        if nbits not in (SAME_BITS, STEP_BITS, self.full_bits) or (nbits + 8) // 8 != len(data):
            raise CodecError(f"change-code payload of {nbits} information bits in {len(data)} bytes "
                             f"(expected {SAME_BITS}, {STEP_BITS} or {self.full_bits})")
        return value >> (pad + 1), nbits

    def info_bits_of(self, payload: bytes) -> int:
        """Information bits of ``payload`` (1, 3 or :attr:`full_bits`); :class:`CodecError` if malformed."""
        return self._unframe(payload)[1]

    # ----------------------------------------------------------- the full word
    def pair_word(self, sx: int, sy: int) -> int:
        """The full word (s_x + P0) P + (s_y + P0) of an index pair."""
        _check_pair(sx, sy, self.p0)
        return (sx + self.p0) * self.levels + (sy + self.p0)

    def word_pair(self, word: int) -> tuple[int, int]:
        """The index pair of a full word; the spare words >= P^2 raise :class:`SpareWordError`.

        This is the only place where a full word becomes a pair: a control message on the
        spare words is to be recognised here.
        """
        if word >= self.levels * self.levels:
            raise SpareWordError(f"full word {word} >= P^2 = {self.levels * self.levels} is a spare codeword")
        ux, uy = divmod(word, self.levels)
        return ux - self.p0, uy - self.p0

    # ----------------------------------------------------------- requests on the spare words
    @property
    def spare_words(self) -> int:
        """Full words that are not index pairs ((2^b)^2 - P^2; 63 for P = 31)."""
        return (1 << self.full_bits) - self.levels ** 2

    def encode_request(self, target: int) -> bytes:
        """A request (``self-triggered-lt`` rule 5) addressed to vessel ``target`` or ``REQUEST_ALL``.

        The full word P^2 + target - 1, framed like a full pair; the last spare word is addressed
        to every receiver and stands in for the ids that do not fit (as :meth:`IndexCodec.encode_request`).
        """
        last = _request_rank(target, self.spare_words)
        return self._frame(self.levels * self.levels + last, self.full_bits)

    def decode_request(self, payload: bytes) -> int | None:
        """The target of a request (a vessel id, or ``REQUEST_ALL``), or None if ``payload`` is none."""
        try:
            word, nbits = self._unframe(payload)
        except CodecError:
            return None
        if nbits != self.full_bits or word < self.levels * self.levels:
            return None
        rank = word - self.levels * self.levels
        return REQUEST_ALL if rank == self.spare_words - 1 else rank + 1

    # ----------------------------------------------------------- messages
    def encode_full(self, sx: int, sy: int) -> bytes:
        return self._frame(self.pair_word(sx, sy), self.full_bits)

    def encode_step(self, dx: int, dy: int) -> bytes:
        try:
            code = CHANGE_STEPS.index((dx, dy))
        except ValueError:
            raise CodecError(f"change ({dx!r}, {dy!r}) is not of at most one level per axis") from None
        return self._frame(code, STEP_BITS)

    def encode_same(self, sx: int, sy: int) -> bytes:
        _check_pair(sx, sy, self.p0)
        return self._frame((sx + sy) & 1, SAME_BITS)

    def parse(self, payload: bytes) -> tuple[str, int, int]:
        """``("same", parity, 0)``, ``("step", dx, dy)`` or ``("full", sx, sy)``; :class:`CodecError` if malformed."""
        word, nbits = self._unframe(payload)
        if nbits == SAME_BITS:
            return "same", word, 0
        if nbits == STEP_BITS:
            return ("step", *CHANGE_STEPS[word])
        return ("full", *self.word_pair(word))

    decode = parse


class ChangeEncoder:
    """The sender's side of the change code: which message carries the next index pair.

    Parameters
    ----------
    codec : ChangeCodec
    full_interval_s : float
        A full pair at least this often (s; ``inf``: only when a change needs one).
    """

    def __init__(self, codec: ChangeCodec, full_interval_s: float) -> None:
        self.codec = codec
        self.full_interval_s = full_interval_s
        self.last: tuple[int, int] | None = None
        self.last_full_s: float | None = None
        self.fulls = 0  # full pairs sent

    def encode(self, value: tuple[int, int], t_s: float, full: bool = False) -> bytes:
        """The payload carrying ``value`` at ``t_s``; ``full`` asks for the full pair."""
        sx, sy = value
        last = self.last
        if (not full and last is not None and self.last_full_s is not None
                and t_s - self.last_full_s < self.full_interval_s - 1e-9):
            dx, dy = sx - last[0], sy - last[1]
            if dx == 0 and dy == 0:
                payload = self.codec.encode_same(sx, sy)
            elif abs(dx) <= 1 and abs(dy) <= 1:
                payload = self.codec.encode_step(dx, dy)
            else:
                full = True
        else:
            full = True
        if full:
            payload = self.codec.encode_full(sx, sy)
            self.last_full_s = t_s
            self.fulls += 1
        self.last = (sx, sy)
        return payload


class ChangeDecoder:
    """One receiver's state of one sender's change code: the held pair and whether it is trusted.

    A decoder starts unsynchronised (nothing held) and is synchronised by a full pair.
    """

    def __init__(self, codec: ChangeCodec) -> None:
        self.codec = codec
        self.held: tuple[int, int] | None = None
        self.synced = False
        self.desyncs = 0  # times the sender was found unsynchronised (parity, range, gap)
        self.ignored = 0  # changes and unchanged messages ignored while unsynchronised

    def lose_sync(self) -> None:
        """Mark the sender unsynchronised (a message was lost or corrupted)."""
        if self.synced:
            self.desyncs += 1
        self.synced = False

    def decode(self, payload: bytes) -> tuple[int, int] | None:
        """The sender's index pair after ``payload``, or None if it cannot be trusted.

        Raises :class:`CodecError` on a malformed payload, and on a change that leaves the
        quantizer range (then the sender is also marked unsynchronised).
        """
        kind, a, b = self.codec.parse(payload)
        if kind == "full":
            self.held = (a, b)
            self.synced = True
            return self.held
        if not self.synced or self.held is None:
            self.ignored += 1
            return None
        sx, sy = self.held
        if kind == "same":
            if (sx + sy) & 1 != a:
                self.lose_sync()
                self.ignored += 1
                return None
            return self.held
        p0 = self.codec.p0
        nx, ny = sx + a, sy + b
        if not (-p0 <= nx <= p0 and -p0 <= ny <= p0):
            self.lose_sync()
            raise CodecError(f"change ({a}, {b}) takes the held pair {self.held} outside [-{p0}, {p0}]")
        self.held = (nx, ny)
        return self.held


_RAW = struct.Struct("<dd")


@dataclass(frozen=True)
class RawCodec(_Validating):
    """Two little-endian float64 velocity components (128 bits): the naive baseline.

    A decoded component must be finite and at most ``max_abs_mps`` in size: a
    bit error in the exponent turns a velocity into, say, 1e300 m/s, which no
    receiver can apply (the sums of such values overflow) and no vessel sails;
    such a payload is malformed, like any other the codec cannot read.
    """

    info_bits: int = 128
    nbytes: int = 16
    max_abs_mps: float = 1.0e3

    def info_bits_of(self, payload: bytes) -> int:
        """Information bits of ``payload``: always 128."""
        return self.info_bits

    def encode(self, vx: float, vy: float) -> bytes:
        return _RAW.pack(vx, vy)

    def decode(self, payload: bytes) -> tuple[float, float]:
        if not isinstance(payload, (bytes, bytearray, memoryview)) or len(payload) != self.nbytes:
            raise CodecError(f"raw payload must be {self.nbytes} bytes")
        vx, vy = _RAW.unpack(payload)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise CodecError("raw payload is not finite")
        if abs(vx) > self.max_abs_mps or abs(vy) > self.max_abs_mps:
            raise CodecError(f"raw velocity ({vx:.3g}, {vy:.3g}) m/s beyond +-{self.max_abs_mps:g} m/s")
        return vx, vy

