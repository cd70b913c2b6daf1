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

Its objects come on the sibling service ``{prefix}/{scene_id}/objects``: per object the state an
object stream gives (pose, velocity, the water's force and torque, the surface under its
centroid) and its outline, as ``SwpObject`` below, sent just before the frame's heights.

    objects = ObjectsReader("swp/scene-1/objects")
    latest = objects.latest()  # the newest Objects waiting, or None
    latest.objects[0].position[0], latest.objects[0].force[1]

The load and the surface are NaN in a frame made while no reader was subscribed to the objects
service (the first one a reader finds in the history, say): they cost the daemon a pass over
the water, so it computes them only when asked.

Run as ``python -m swp_client.shm SERVICE [--objects SERVICE] [--frames N] [--out DIR]`` it
prints one JSON line per frame (and writes each as raw little-endian float32
``DIR/SEQUENCE.f32``); with ``--objects`` each line has the frame's objects (NaN as null).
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


OUTLINE_VERTICES = 32


class SwpObject(ctypes.Structure):
    """``swp::shm::ShmObject``, field for field (368 bytes, 8-aligned)."""

    _fields_ = [
        ("object_id", ctypes.c_uint64),
        ("vertices", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("position", ctypes.c_double * 2),
        ("angle", ctypes.c_double),
        ("velocity", ctypes.c_double * 2),
        ("angular_velocity", ctypes.c_double),
        ("force", ctypes.c_double * 2),
        ("torque", ctypes.c_double),
        ("surface", ctypes.c_double),
        ("surface_gradient", ctypes.c_double * 2),
        ("xy", (ctypes.c_float * 2) * OUTLINE_VERTICES),
    ]

    @staticmethod
    def type_name() -> str:
        """The name the Rust side gives the type; iceoryx2 checks that both agree."""
        return "SwpObject"

    def has_load(self) -> bool:
        """Whether this frame carries the load and the surface (see the module's notes)."""
        return self.torque == self.torque

    def outline(self):
        """The outline's vertices in use, ``[(x, y), ...]``."""
        return [(p[0], p[1]) for p in self.xy[: min(self.vertices, OUTLINE_VERTICES)]]

    def as_dict(self) -> dict:
        """The state as JSON-ready values, NaN as None."""

        def num(x):
            return None if x != x else x

        return {
            "id": self.object_id,
            "position": list(self.position),
            "angle": self.angle,
            "velocity": list(self.velocity),
            "angular_velocity": self.angular_velocity,
            "force": [num(f) for f in self.force],
            "torque": num(self.torque),
            "surface": num(self.surface),
            "surface_gradient": [num(g) for g in self.surface_gradient],
            "vertices": self.vertices,
        }


assert ctypes.sizeof(SwpObject) == 368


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


class Objects:
    """One received objects sample, copied out (a few hundred bytes per object) and given back
    at once, so holding it never counts against the subscriber's borrowed samples."""

    def __init__(self, sample):
        header = sample.user_header().contents
        n = sample.header.number_of_elements
        self.header = FrameHeader.from_buffer_copy(header)
        self.objects = (SwpObject * n).from_buffer_copy((SwpObject * n).from_address(sample.payload_ptr))
        sample.delete()


def _subscribe(service_name: str, element, timeout: float):
    """A node and a subscriber of the daemon's service `service_name` of `element` slices,
    waiting up to `timeout` seconds for the daemon to create it (a renderer may start first)."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    name = iox2.ServiceName.new(service_name)
    deadline = time.monotonic() + timeout
    while True:
        try:
            service = node.service_builder(name).publish_subscribe(iox2.Slice[element]).user_header(FrameHeader).open()
            return node, service, service.subscriber_builder().create()
        except iox2.PublishSubscribeOpenError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


class ObjectsReader:
    """A subscriber to a scene's objects service."""

    def __init__(self, service_name: str, timeout: float = 10.0):
        self._node, self._service, self._subscriber = _subscribe(service_name, SwpObject, timeout)

    def latest(self):
        """The newest objects sample waiting (older ones are skipped), or None."""
        latest = None
        while True:
            sample = self._subscriber.receive()
            if sample is None:
                return latest
            latest = Objects(sample)


class Reader:
    """A subscriber to a scene's height service."""

    def __init__(self, service_name: str, timeout: float = 10.0):
        self._node, self._service, self._subscriber = _subscribe(service_name, ctypes.c_float, timeout)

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
    p.add_argument("--objects", help="objects service, e.g. swp/scene-1/objects: add each frame's objects")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args(argv)
    # Objects first: the daemon delivers each service's history as it connects its readers, so
    # a height frame found in the history then has its objects waiting.
    objects = ObjectsReader(args.objects, timeout=args.timeout) if args.objects else None
    reader = Reader(args.service, timeout=args.timeout)
    held = None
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
        if objects is not None:
            # Sent just before the heights: the frame's objects are waiting (or already held),
            # or, for a frame from the history, on their way.
            deadline = time.monotonic() + 0.5
            while True:
                newer = objects.latest()
                if newer is not None:
                    held = newer
                if h.objects == 0 or (held is not None and held.header.sequence >= h.sequence):
                    break
                if time.monotonic() > deadline:
                    break
                time.sleep(0.001)
            if h.objects > 0 and held is not None and held.header.sequence == h.sequence:
                line["objects"] = [o.as_dict() for o in held.objects]
            else:
                line["objects"] = []
        frame.release()
        print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
