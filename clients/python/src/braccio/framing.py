"""Wire frames as the gateway speaks them: protobuf's length-delimited format, a base-128 varint
byte count (at most 5 bytes: lengths are 32-bit) followed by that many bytes of one message.
Python's protobuf has no public helper for it, so it is written here, once for both clients."""

from __future__ import annotations

from typing import List

#: What the clients accept from the gateway, as braccio::Client does (the gateway's own answers
#: are not bounded by its limits.max_frame_bytes: a Pong echoes up to that much).
MAX_SERVER_FRAME_BYTES = 64 << 20

_MAX_PREFIX_BYTES = 5


class FrameError(Exception):
    """The byte stream cannot be read as wire frames (the connection must be dropped)."""


def encode_length(size: int) -> bytes:
    if size < 0 or size > 0xFFFFFFFF:
        raise ValueError(f"a wire frame's length must be 0..{0xFFFFFFFF}, got {size}")
    out = bytearray()
    while True:
        byte = size & 0x7F
        size >>= 7
        if size:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def encode_frame(message) -> bytes:
    """The frame (length prefix and body) of a protobuf message."""
    body = message.SerializeToString()
    return encode_length(len(body)) + body


class FrameDecoder:
    """A push parser: feed() it bytes as they arrive, it returns every whole body. The length is
    checked against max_frame_bytes as soon as the prefix is complete, before the body is
    buffered; after a bad or oversized prefix it raises FrameError and stays failed."""

    def __init__(self, max_frame_bytes: int = MAX_SERVER_FRAME_BYTES):
        self.max_frame_bytes = max_frame_bytes
        self._buffer = bytearray()
        self._failed: FrameError | None = None

    @property
    def mid_frame(self) -> bool:
        """True while part of a frame has arrived but not all of it."""
        return bool(self._buffer)

    def feed(self, data: bytes) -> List[bytes]:
        if self._failed:
            raise self._failed
        self._buffer += data
        bodies: List[bytes] = []
        at = 0  # consumed bytes, dropped from the buffer once at the end
        try:
            while at < len(self._buffer):
                length = 0
                prefix = 0
                complete = False
                for prefix, byte in enumerate(self._buffer[at : at + _MAX_PREFIX_BYTES], start=1):
                    length |= (byte & 0x7F) << (7 * (prefix - 1))
                    if not byte & 0x80:
                        complete = True
                        break
                if not complete:
                    if len(self._buffer) - at >= _MAX_PREFIX_BYTES:
                        self._failed = FrameError(
                            "the gateway sent a length prefix longer than 5 bytes "
                            "(not a 32-bit varint)"
                        )
                        raise self._failed
                    break
                if length > self.max_frame_bytes or length > 0xFFFFFFFF:
                    self._failed = FrameError(
                        f"the gateway announced a frame of {length} bytes, more than the "
                        f"{self.max_frame_bytes} this client accepts"
                    )
                    raise self._failed
                if len(self._buffer) - at - prefix < length:
                    break
                bodies.append(bytes(self._buffer[at + prefix : at + prefix + length]))
                at += prefix + length
        finally:
            del self._buffer[:at]
        return bodies
