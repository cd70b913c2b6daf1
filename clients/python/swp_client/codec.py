"""Decoder of the SWPZ height-field codec (see src/field/codec.rs for the format).

Every step is a whole-array numpy operation: the 2-bit symbols are unpacked with shifts, the
cells whose symbol is 3 take their codes (and payloads) in order, and the Lorenzo prediction
is undone as a 2D prefix sum: escaped cells carry a residual of 0, so
``q = cumsum(cumsum(r, axis=0), axis=1)`` in wrapping int32, exactly as the Rust decoder.
"""

import struct

import numpy as np
import zstandard

MAGIC = b"SWPZ"
VERSION = 2
HEADER = 28
OTHER, LONG, ESCAPE = 3, 0xFE, 0xFF
MAX_CELLS = 1 << 26


class CodecError(ValueError):
    """The bytes are not a valid SWPZ frame."""


def max_sections(cells):
    """The most bytes a frame's sections can hold (every cell a long residual)."""
    return -(-cells // 4) + 5 * cells


def _decompress(data, limit):
    try:
        # python-zstandard sizes its output from the frame's content-size field when there is
        # one and ignores max_output_size then, so a hostile frame could claim any size: check
        # it first. Exactly one zstd frame, as the Rust decoder requires.
        size = zstandard.frame_content_size(data)
        if size > limit:
            raise CodecError(f"frame claims {size} bytes of sections, at most {limit} fit its cells")
        out = zstandard.ZstdDecompressor().decompress(data, max_output_size=limit, allow_extra_data=False)
    except zstandard.ZstdError as e:
        raise CodecError(f"zstd: {e}") from e
    if len(out) > limit:
        raise CodecError("sections larger than the frame's cells allow")
    return np.frombuffer(out, np.uint8)


def decode_swpz(frame: bytes):
    """Returns (nx, ny, max_error, values[ny, nx] float32)."""
    if len(frame) < HEADER or frame[:4] != MAGIC:
        raise CodecError("missing SWPZ header")
    if frame[4] != VERSION:
        raise CodecError(f"unknown version {frame[4]}")
    nx, ny = struct.unpack_from("<II", frame, 8)
    (bound,) = struct.unpack_from("<d", frame, 16)
    step = np.frombuffer(frame, "<f4", count=1, offset=24)[0]
    cells = nx * ny
    if cells > MAX_CELLS or not (bound > 0 and np.isfinite(bound)) or not (step > 0 and np.isfinite(step)):
        raise CodecError("bad header")
    stream = _decompress(frame[HEADER:], max_sections(cells))

    n_symbols = -(-cells // 4)
    if len(stream) < n_symbols:
        raise CodecError("stream cut short")
    packed = stream[:n_symbols]
    symbols = ((packed[:, None] >> np.array([0, 2, 4, 6], np.uint8)) & 3).reshape(-1)
    if np.any(symbols[cells:]):
        raise CodecError("unused symbol bits set")
    symbols = symbols[:cells]
    other = np.flatnonzero(symbols == OTHER)
    codes = stream[n_symbols : n_symbols + len(other)]
    if len(codes) != len(other):
        raise CodecError("stream cut short")
    if np.any(codes < OTHER):
        raise CodecError("a code below 3 in the codes section")
    carried = codes >= LONG
    payload = stream[n_symbols + len(other) :]
    if len(payload) != 4 * int(carried.sum()):
        raise CodecError("payload length does not match the codes")
    payload = payload.view("<u4")

    z = symbols.astype(np.int32)
    z[other] = codes
    residual = (z >> 1) ^ -(z & 1)
    cells_carried, kinds = other[carried], codes[carried]
    longs, escapes = kinds == LONG, kinds == ESCAPE
    residual[cells_carried[longs]] = payload[longs].view("<i4")
    residual[cells_carried[escapes]] = 0
    q = np.cumsum(np.cumsum(residual.reshape(ny, nx), axis=0, dtype=np.int32), axis=1, dtype=np.int32)
    values = np.multiply(q.reshape(-1).astype(np.float32), step, dtype=np.float32)
    values[cells_carried[escapes]] = payload[escapes].view("<f4")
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
