"""Quantizer Q_{V0,P} (eq. 4) and the bit-packed index codec."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvfleet.agents.quantizer import CodecError, IndexCodec, RawCodec, dequantize, index_bits, quantize, quantize_index

V0, P = 3.0, 31
P0 = 15


def test_zero_interval_is_closed():
    h = V0 / P
    assert quantize_index(0.0, V0, P) == 0
    assert quantize_index(h, V0, P) == 0
    assert quantize_index(-h, V0, P) == 0
    assert quantize_index(math.nextafter(h, 1.0), V0, P) == 1
    assert quantize_index(math.nextafter(-h, -1.0), V0, P) == -1


@pytest.mark.parametrize("s", range(1, P0 + 1))
def test_interval_edges_follow_eq4(s):
    # (2s-1)V0/P < m <= (2s+1)V0/P  =>  index s; upper edge included, lower excluded
    upper = (2 * s + 1) * V0 / P
    lower = (2 * s - 1) * V0 / P
    assert quantize_index(upper, V0, P) == s
    assert quantize_index(math.nextafter(lower, 10.0), V0, P) == s
    assert quantize_index(lower, V0, P) == s - 1
    assert quantize_index(-upper, V0, P) == -s
    assert quantize(upper, V0, P) == pytest.approx(2 * s * V0 / P)


@pytest.mark.parametrize("m", [V0, 3.2, 100.0, 1e300, math.inf])
def test_saturation(m):
    assert quantize_index(m, V0, P) == P0
    assert quantize_index(-m, V0, P) == -P0


def test_nan_rejected():
    with pytest.raises(ValueError):
        quantize_index(math.nan, V0, P)


@given(st.floats(-10, 10, allow_nan=False), st.sampled_from([1, 3, 5, 31, 63, 255]), st.floats(0.5, 8))
def test_index_range_and_error_bound(m, levels, v0):
    s = quantize_index(m, v0, levels)
    p0 = (levels - 1) // 2
    assert -p0 <= s <= p0
    if abs(m) <= v0:  # inside the range the error is at most half a step
        assert abs(dequantize(s, v0, levels) - m) <= v0 / levels * (1 + 1e-12)
    assert quantize_index(-m, v0, levels) == -s  # Q[-m] = -Q[m] (third case of eq. 4)


def test_codec_sizes():
    c = IndexCodec(31)
    assert index_bits(31) == 5 and c.info_bits == 10 and c.nbytes == 2
    assert IndexCodec(255).info_bits == 16
    assert IndexCodec(3).info_bits == 4


@pytest.mark.parametrize("levels", [1, 3, 31, 33, 255])
def test_codec_round_trip_every_index(levels):
    c = IndexCodec(levels)
    p0 = (levels - 1) // 2
    seen = set()
    for sx in range(-p0, p0 + 1):
        for sy in range(-p0, p0 + 1):
            b = c.encode(sx, sy)
            assert len(b) == c.nbytes
            assert c.decode(b) == (sx, sy)
            seen.add(b)
    assert len(seen) == levels * levels


@pytest.mark.parametrize("bad", [(16, 0), (0, -16), (100, 0), (1.0, 0), (True, 0)])
def test_codec_rejects_out_of_range(bad):
    with pytest.raises(CodecError):
        IndexCodec(31).encode(*bad)


@pytest.mark.parametrize("payload", [b"", b"\x00", b"\x00\x00\x00", b"\x00\x01", b"\xff\xc0", b"\xf8\x00", "ab"])
def test_codec_rejects_malformed(payload):
    # wrong length, non-zero padding, index word 31 (>= P), non-bytes
    with pytest.raises(CodecError):
        IndexCodec(31).decode(payload)


def test_codec_rejects_all_invalid_two_byte_words():
    c = IndexCodec(31)
    valid = sum(c.is_valid(w.to_bytes(2, "big")) for w in range(1 << 16))
    assert valid == 31 * 31


def test_raw_codec():
    r = RawCodec()
    assert r.decode(r.encode(0.1, -2.5)) == (0.1, -2.5)
    assert r.info_bits == 128
    with pytest.raises(CodecError):
        r.decode(b"\x00" * 15)
    with pytest.raises(CodecError):
        r.decode(r.encode(math.nan, 0.0))
    with pytest.raises(CodecError, match="beyond"):
        r.decode(r.encode(1e300, 0.0))  # finite, but a flipped exponent bit, not a velocity
    assert r.decode(r.encode(-1e3, 1e3)) == (-1e3, 1e3)


@pytest.mark.parametrize("levels", [3, 5, 31, 33, 63])
@pytest.mark.parametrize("coding", ["index", "change"])
def test_requests_use_the_spare_words_of_the_index_pair(levels, coding):
    from usvfleet.agents.quantizer import REQUEST_ALL, ChangeCodec

    c = IndexCodec(levels) if coding == "index" else ChangeCodec(levels)
    assert c.spare_words == (1 << c.info_bits) - levels ** 2
    full = c.encode(0, 0) if coding == "index" else c.encode_full(0, 0)
    words = {}
    for target in range(1, c.spare_words):
        payload = c.encode_request(target)
        # the full pair's width: a request is no longer than an index message
        assert len(payload) == len(full) and c.info_bits_of(payload) == c.info_bits
        with pytest.raises(CodecError):
            c.decode(payload)  # never an index pair
        words[payload] = c.decode_request(payload)
    assert len(words) == c.spare_words - 1  # one word per addressable vessel
    assert list(words.values()) == list(range(1, c.spare_words))
    assert c.decode_request(c.encode_request(REQUEST_ALL)) == REQUEST_ALL
    assert c.decode_request(c.encode_request(c.spare_words + 5)) == REQUEST_ALL  # ids that do not fit: everyone
    assert c.decode_request(full) is None and c.decode_request(b"\x00") is None
    for bad in (0, -2, True, 1.0):
        with pytest.raises(CodecError):
            c.encode_request(bad)
# ---------------------------------------------------------------- the change code
from usvfleet.agents.quantizer import (  # noqa: E402
    CHANGE_STEPS,
    ChangeCodec,
    ChangeDecoder,
    ChangeEncoder,
    SpareWordError,
)

CHANGE = ChangeCodec(P)
pairs = st.tuples(st.integers(-P0, P0), st.integers(-P0, P0))


def test_change_code_messages_are_1_3_or_10_bits_in_whole_bytes():
    for payload, bits in ((CHANGE.encode_same(3, 4), 1), (CHANGE.encode_step(1, -1), 3),
                          (CHANGE.encode_full(-15, 15), 10)):
        assert CHANGE.info_bits_of(payload) == bits
        assert len(payload) == (bits + 8) // 8  # information bits, the end bit, zero padding
    assert CHANGE.info_bits == 10 and len(CHANGE_STEPS) == 8
    assert CHANGE.parse(CHANGE.encode_same(3, 4)) == ("same", 1, 0)
    assert all(CHANGE.parse(CHANGE.encode_step(*d)) == ("step", *d) for d in CHANGE_STEPS)


@given(pairs)
def test_full_word_round_trip_and_spare_words(pair):
    word = CHANGE.pair_word(*pair)
    assert 0 <= word < P * P
    assert CHANGE.word_pair(word) == pair
    assert CHANGE.parse(CHANGE.encode_full(*pair)) == ("full", *pair)


def test_spare_full_words_are_rejected_in_one_place():
    for word in (P * P, 1023):  # the 63 words >= P^2 of a 10-bit full message
        with pytest.raises(SpareWordError):
            CHANGE.word_pair(word)
        payload = CHANGE._frame(word, 10)
        assert CHANGE.info_bits_of(payload) == 10
        assert not CHANGE.is_valid(payload)


@pytest.mark.parametrize("payload", [b"", b"\x00", b"\x20", b"\x08\x00", b"\x01", b"\x00\x80", b"\x12\x34\x56"])
def test_malformed_change_payloads_raise_codec_error(payload):
    with pytest.raises(CodecError):
        CHANGE.parse(payload)
    assert not CHANGE.is_valid(payload)


@given(st.binary(max_size=4))
def test_any_bytes_parse_or_raise_codec_error(payload):
    try:
        kind, a, b = CHANGE.parse(payload)
    except CodecError:
        return
    assert kind in ("same", "step", "full")
    assert CHANGE.info_bits_of(payload) in (1, 3, 10)


@given(st.lists(pairs, min_size=1, max_size=40), st.sampled_from([0.25, 1.0, math.inf]))
def test_change_code_round_trip_on_a_perfect_link(seq, full_s):
    enc, dec = ChangeEncoder(CHANGE, full_s), ChangeDecoder(CHANGE)
    bits = 0
    for k, pair in enumerate(seq):
        payload = enc.encode(pair, 0.1 * k)
        bits += CHANGE.info_bits_of(payload)
        assert dec.decode(payload) == pair
    assert dec.synced and dec.desyncs == 0 and dec.ignored == 0
    assert bits <= 10 * len(seq)  # never longer than the index pair


def test_change_code_message_kinds_and_full_interval():
    enc = ChangeEncoder(CHANGE, 1.0)
    sizes = [CHANGE.info_bits_of(enc.encode(p, t)) for p, t in
             (((0, 0), 0.0), ((0, 0), 0.2), ((1, -1), 0.4), ((3, -1), 0.6), ((3, -1), 0.8), ((3, 0), 1.6))]
    # first: full; unchanged: 1; one level: 3; two levels: full; unchanged; 1.0 s after the last full: full
    assert sizes == [10, 1, 3, 10, 1, 10]
    assert enc.fulls == 3
    assert CHANGE.info_bits_of(enc.encode((3, 0), 1.7, full=True)) == 10  # asked for by the strategy


def test_scripted_loss_is_detected_and_resynchronised():
    enc, dec = ChangeEncoder(CHANGE, math.inf), ChangeDecoder(CHANGE)
    assert dec.decode(enc.encode((2, 3), 0.0)) == (2, 3)
    enc.encode((3, 3), 0.1)  # lost: one level on x flips the parity of s_x + s_y
    assert dec.decode(enc.encode((3, 3), 0.2)) is None  # the unchanged message's parity disagrees
    assert not dec.synced and dec.desyncs == 1
    assert dec.decode(enc.encode((4, 3), 0.3)) is None  # changes are ignored until a full pair
    assert dec.held == (2, 3) and dec.ignored == 2
    assert dec.decode(enc.encode((4, 3), 0.4, full=True)) == (4, 3)
    assert dec.synced and dec.decode(enc.encode((5, 4), 0.5)) == (5, 4)


def test_a_change_leaving_the_range_is_malformed_and_unsynchronises():
    dec = ChangeDecoder(CHANGE)
    dec.decode(CHANGE.encode_full(P0, 0))
    with pytest.raises(CodecError):
        dec.decode(CHANGE.encode_step(1, 0))
    assert not dec.synced and dec.held == (P0, 0)
    assert dec.decode(CHANGE.encode_step(-1, 0)) is None


def test_a_receiver_starts_unsynchronised():
    dec = ChangeDecoder(CHANGE)
    assert dec.decode(CHANGE.encode_same(0, 0)) is None and dec.decode(CHANGE.encode_step(0, 1)) is None
    assert dec.desyncs == 0 and dec.ignored == 2
