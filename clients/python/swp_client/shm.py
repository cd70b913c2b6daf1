"""Shared-memory height maps from swpd through iceoryx2 0.10, mapped into numpy without a copy.

A scene with the shared-memory path on (``EnableSharedMemory``, or ``[output] shared_memory =
true`` in its scene file) publishes every height field on the iceoryx2 service
``{prefix}/{scene_id}/height`` (``swp/scene-1/height`` by default): a slice of float32, row-major
``ny × nx``, with the user header ``SwpFrameHeader`` below.

    reader = Reader("swp/scene-1/height")
    frame = reader.wait()
    frame.heights          # numpy (ny, nx) float32 array over the shared memory itself
    frame.header.time      # simulated time, s
    frame.release()        # give the sample back (or let the Frame go)

The array reads the publisher's sample in place: it is valid while the Frame is held. A reader
holds at most ``subscriber_borrowed`` frames at once (2 by default); release them as you go.

Run as ``python -m swp_client.shm SERVICE [--frames N] [--out DIR]`` it prints one JSON line
per frame (and writes each as raw little-endian float32 ``DIR/SEQUENCE.f32``).
"""

import argparse
import ctypes
import json
import os
import sys
import time

import iceoryx2 as iox2
import numpy as np


class FrameHeader(ctypes.Structure):
    """``swp::shm::FrameHeader``, field for field (96 bytes, 8-aligned)."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("time", ctypes.c_double),
        ("origin_x", ctypes.c_double),
        ("origin_y", ctypes.c_double),
        ("cell", ctypes.c_double),
        ("nx", ctypes.c_uint32),
        ("ny", ctypes.c_uint32),
        ("published_unix_micros", ctypes.c_uint64),
        ("objects", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("scene_id", ctypes.c_char * 32),
    ]

    @staticmethod
    def type_name() -> str:
        """The name the Rust side gives the type; iceoryx2 checks that both agree."""
        return "SwpFrameHeader"


assert ctypes.sizeof(FrameHeader) == 96


class Frame:
    """One received frame: its header and its heights, both read in place."""

    def __init__(self, sample):
        self._sample = sample
        self.header = sample.user_header().contents
        # iceoryx2 0.10's Python `payload()` sizes the slice in bytes, not elements (upstream
        # bug): take the element count from the sample header instead.
        n = sample.header.number_of_elements
        assert n == self.header.nx * self.header.ny, "a frame holds nx·ny heights"
        cells = (ctypes.c_float * n).from_address(sample.payload_ptr)
        self.heights = np.ctypeslib.as_array(cells).reshape(self.header.ny, self.header.nx)

    @property
    def scene_id(self) -> str:
        return self.header.scene_id.decode()

    def release(self):
        """Gives the sample back to the publisher; `heights` must not be read after this."""
        if self._sample is not None:
            self.heights = None
            self.header = None
            self._sample.delete()
            self._sample = None


class Reader:
    """A subscriber to a scene's height service."""

    def __init__(self, service_name: str, timeout: float = 10.0):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self._node = (
            iox2.NodeBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
        )
        name = iox2.ServiceName.new(service_name)
        deadline = time.monotonic() + timeout
        while True:
            try:
                service = (
                    self._node.service_builder(name)
                    .publish_subscribe(iox2.Slice[ctypes.c_float])
                    .user_header(FrameHeader)
                    .open()
                )
                break
            except iox2.PublishSubscribeOpenError:
                # The daemon creates the service; wait for it (a renderer may start first).
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        self._service = service
        self._subscriber = service.subscriber_builder().create()

    def receive(self):
        """The oldest frame not yet received, or None."""
        sample = self._subscriber.receive()
        return None if sample is None else Frame(sample)

    def wait(self, timeout: float = 10.0) -> Frame:
        """The next frame, waiting up to `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            frame = self.receive()
            if frame is not None:
                return frame
            if time.monotonic() > deadline:
                raise TimeoutError(f"no frame within {timeout} s")
            time.sleep(0.001)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("service", help="height service, e.g. swp/scene-1/height")
    p.add_argument("--frames", type=int, default=10, help="frames to read, then exit")
    p.add_argument("--out", help="write each frame as DIR/SEQUENCE.f32")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args(argv)
    reader = Reader(args.service, timeout=args.timeout)
    print(json.dumps({"subscribed": args.service}), flush=True)
    for _ in range(args.frames):
        frame = reader.wait(args.timeout)
        h = frame.header
        if args.out:
            frame.heights.astype("<f4", copy=False).tofile(os.path.join(args.out, f"{h.sequence}.f32"))
        line = {
            "scene_id": frame.scene_id,
            "sequence": h.sequence,
            "time": h.time,
            "nx": h.nx,
            "ny": h.ny,
            "cell": h.cell,
            "origin": [h.origin_x, h.origin_y],
            "zero_copy": frame.heights.ctypes.data == frame._sample.payload_ptr,
        }
        frame.release()
        print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
