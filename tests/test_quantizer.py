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


@pytest.mark.parametrize("levels", [3, 5, 31, 33, 63])
def test_requests_use_the_spare_words_of_the_index_pair(levels):
    from usvfleet.agents.quantizer import REQUEST_ALL

    c = IndexCodec(levels)
    assert c.spare_words == (1 << c.info_bits) - levels ** 2
    words = {}
    for target in range(1, c.spare_words):
        payload = c.encode_request(target)
        assert len(payload) == c.nbytes  # the index width: a request is no longer than an index message
        with pytest.raises(CodecError):
            c.decode(payload)  # never an index pair
        words[payload] = c.decode_request(payload)
    assert len(words) == c.spare_words - 1  # one word per addressable vessel
    assert list(words.values()) == list(range(1, c.spare_words))
    assert c.decode_request(c.encode_request(REQUEST_ALL)) == REQUEST_ALL
    assert c.decode_request(c.encode_request(c.spare_words + 5)) == REQUEST_ALL  # ids that do not fit: everyone
    assert c.decode_request(c.encode(0, 0)) is None and c.decode_request(b"\x00") is None
    for bad in (0, -2, True, 1.0):
        with pytest.raises(CodecError):
            c.encode_request(bad)
