"""Decodes an SWPZ frame file and writes the values as little-endian float32 (for tests that
check this decoder against the Rust one): python -m swp_client.decode_file FRAME OUT."""

import sys

from swp_client.codec import decode_swpz


def main(argv=None):
    frame_path, out_path = (argv or sys.argv[1:])[:2]
    with open(frame_path, "rb") as f:
        _, _, _, values = decode_swpz(f.read())
    with open(out_path, "wb") as f:
        f.write(values.astype("<f4").tobytes())
    return 0


if __name__ == "__main__":
    sys.exit(main())
