"""Decoder of the SWPZ height-field codec (see src/field/codec.rs for the format).

The residual stream is parsed with numpy (markers are rare and walked one by one), and the
Lorenzo prediction is undone as a 2D prefix sum: escaped cells carry a residual of 0, so
``q = cumsum(cumsum(r, axis=0), axis=1)`` in wrapping int64, exactly as the Rust decoder.
"""

import struct

import numpy as np
import zstandard

MAGIC = b"SWPZ"
LONG, ESCAPE = 0xFE, 0xFF
MAX_CELLS = 1 << 26


class CodecError(ValueError):
    """The bytes are not a valid SWPZ frame."""


def decode_swpz(frame: bytes):
    """Returns (nx, ny, max_error, values[ny, nx] float32)."""
    if len(frame) < 24 or frame[:4] != MAGIC:
        raise CodecError("missing SWPZ header")
    if frame[4] != 1:
        raise CodecError(f"unknown version {frame[4]}")
    nx, ny = struct.unpack_from("<II", frame, 8)
    (bound,) = struct.unpack_from("<d", frame, 16)
    cells = nx * ny
    if cells > MAX_CELLS or not (bound > 0 and np.isfinite(bound)):
        raise CodecError("bad header")
    stream = np.frombuffer(zstandard.ZstdDecompressor().decompress(frame[24:], max_output_size=cells * 9), np.uint8)

    residual = np.zeros(cells, np.int64)
    escaped = np.zeros(cells, bool)
    raw = np.zeros(cells, np.float32)
    candidates = np.flatnonzero(stream >= LONG)
    if len(candidates) == 0:
        if len(stream) != cells:
            raise CodecError("stream length does not match the frame")
        codes = stream.astype(np.int64)
        residual = (codes >> 1) ^ -(codes & 1)
    else:
        # Walk the markers in order; bytes inside a marker's payload are not markers.
        plain = np.ones(len(stream), bool)
        cell_of_byte = np.full(len(stream), -1, np.int64)
        skip_until, cell_shift = 0, 0
        spans = []
        for pos in candidates:
            if pos < skip_until:
                continue
            width = 8 if stream[pos] == LONG else 4
            if pos + width >= len(stream):
                raise CodecError("stream cut short")
            plain[pos + 1 : pos + 1 + width] = False
            spans.append((pos, width))
            skip_until = pos + 1 + width
        # Each cell starts at a byte that is not payload: marker bytes and plain residual bytes.
        starts = np.flatnonzero(plain)
        if len(starts) != cells:
            raise CodecError("stream length does not match the frame")
        cell_of_byte[starts] = np.arange(cells)
        codes = stream[starts].astype(np.int64)
        residual = (codes >> 1) ^ -(codes & 1)
        for pos, width in spans:
            k = cell_of_byte[pos]
            payload = stream[pos + 1 : pos + 1 + width].tobytes()
            if width == 8:
                residual[k] = struct.unpack("<q", payload)[0]
            else:
                residual[k] = 0
                escaped[k] = True
                raw[k] = np.frombuffer(payload, "<f4")[0]
    with np.errstate(over="ignore"):
        q = np.cumsum(np.cumsum(residual.reshape(ny, nx), axis=0), axis=1)
    values = (q.astype(np.float64) * (2.0 * bound)).astype(np.float32).reshape(-1)
    values[escaped] = raw[escaped]
    return nx, ny, bound, values.reshape(ny, nx)


def decode_frame(frame):
    """A ``swp.v1.HeightFrame`` as a float32 array of shape [ny, nx] (row y, column x)."""
    from .swp.v1 import swp_pb2 as pb

    if frame.codec == pb.CODEC_RAW_F32:
        return np.frombuffer(frame.data, "<f4").reshape(frame.ny, frame.nx)
    nx, ny, _, values = decode_swpz(frame.data)
    if (nx, ny) != (frame.nx, frame.ny):
        raise CodecError(f"frame says {frame.nx}×{frame.ny}, data holds {nx}×{ny}")
    return values
