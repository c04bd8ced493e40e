"""Wire framing without a gateway: the varint prefix at its byte boundaries, frames split and
joined across reads, and the limits the decoder enforces."""

import pytest

from braccio.framing import FrameDecoder, FrameError, encode_frame, encode_length
from braccio.v1 import api_pb2


@pytest.mark.parametrize(
    "size, prefix",
    [
        (0, b"\x00"),
        (127, b"\x7f"),
        (128, b"\x80\x01"),
        (300, b"\xac\x02"),
        (16383, b"\xff\x7f"),
        (16384, b"\x80\x80\x01"),
        (0xFFFFFFFF, b"\xff\xff\xff\xff\x0f"),
    ],
)
def test_the_length_prefix_is_protobufs_varint(size, prefix):
    assert encode_length(size) == prefix


def test_a_length_outside_32_bits_is_refused():
    with pytest.raises(ValueError, match="0..4294967295"):
        encode_length(1 << 32)


def test_a_frame_is_the_prefix_then_the_serialized_message():
    m = api_pb2.ClientMessage(request_id=7)
    m.ping.payload = b"x" * 200
    frame = encode_frame(m)
    body = m.SerializeToString()
    assert frame == encode_length(len(body)) + body
    assert len(body) > 127  # a two-byte prefix


def test_frames_split_at_every_byte_and_joined_decode_to_the_same_bodies():
    bodies = [b"", b"a", b"b" * 127, b"c" * 128, b"d" * 20000]
    stream = b"".join(encode_length(len(b)) + b for b in bodies)
    for step in (1, 2, 3, 7, 128, len(stream)):
        decoder = FrameDecoder()
        out = []
        for i in range(0, len(stream), step):
            out += decoder.feed(stream[i : i + step])
        assert out == bodies, f"fed {step} bytes at a time"
        assert not decoder.mid_frame


def test_a_half_received_frame_is_held_until_its_last_byte():
    decoder = FrameDecoder()
    assert decoder.feed(encode_length(5) + b"abc") == []
    assert decoder.mid_frame
    assert decoder.feed(b"de") == [b"abcde"]


def test_an_oversized_length_is_refused_before_its_body_arrives_and_the_decoder_stays_failed():
    decoder = FrameDecoder(max_frame_bytes=100)
    assert decoder.feed(encode_length(100) + b"x" * 100) == [b"x" * 100]
    with pytest.raises(FrameError, match="101 bytes, more than the 100"):
        decoder.feed(encode_length(101))
    with pytest.raises(FrameError):
        decoder.feed(encode_length(1) + b"y")


def test_a_prefix_longer_than_five_bytes_is_refused():
    decoder = FrameDecoder()
    with pytest.raises(FrameError, match="longer than 5 bytes"):
        decoder.feed(b"\x80\x80\x80\x80\x80")
