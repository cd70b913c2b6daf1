"""A game server's loop against swpd: create a pond, drive a boat in a circle through
StreamObjectPoses at 60 Hz, stream the height field and print the wave height at the boat.

    python clients/python/game_server.py --address 127.0.0.1:50051 --seconds 10
"""

import argparse
import math
import queue
import sys
import threading
import time

import grpc

from swp_client import decode_frame, pb, rpc

POND = """
[domain]
min = [0.0, 0.0]
max = [6.0, 6.0]
[solver]
spacing = 0.05
[[water]]
rect = { min = [0.0, 0.0], max = [6.0, 6.0] }
depth = 0.3
[[object]]
box = { center = [4.5, 3.0], size = [0.5, 0.2] }
depth = 0.6
"""

CENTRE, RADIUS, SPEED = (3.0, 3.0), 1.5, 1.2  # m, m, m/s


def boat_pose(t):
    """Pose on the circle at time t: heading along the circle, velocity tangential."""
    w = SPEED / RADIUS
    a = w * t
    x, y = CENTRE[0] + RADIUS * math.cos(a), CENTRE[1] + RADIUS * math.sin(a)
    vx, vy = -SPEED * math.sin(a), SPEED * math.cos(a)
    return pb.ObjectPose(
        position=pb.Vec2(x=x, y=y), angle=a + math.pi / 2, velocity=pb.Vec2(x=vx, y=vy), angular_velocity=w
    )


def height_at(frame, heights, x, y):
    """Nearest cell of a decoded frame to (x, y)."""
    i = int((x - frame.origin.x) / frame.cell)
    j = int((y - frame.origin.y) / frame.cell)
    i, j = min(max(i, 0), frame.nx - 1), min(max(j, 0), frame.ny - 1)
    return float(heights[j, i])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--address", default="127.0.0.1:50051")
    ap.add_argument("--token", default=None, help="access token, if the daemon requires one")
    ap.add_argument("--seconds", type=float, default=10.0, help="wall seconds to drive the boat")
    ap.add_argument("--rate", type=float, default=60.0, help="pose updates per second")
    args = ap.parse_args(argv)

    metadata = [("authorization", f"Bearer {args.token}")] if args.token else None
    channel = grpc.insecure_channel(args.address)
    sim = rpc.SimulationStub(channel)
    created = sim.CreateScene(pb.CreateSceneRequest(toml=POND, name="game-server-pond"), metadata=metadata)
    scene = created.scene_id
    info = sim.GetScene(pb.GetSceneRequest(scene_id=scene), metadata=metadata)
    boat = info.objects[0].object_id
    print(f"scene {scene}: {created.particles} particles on {created.backend}, boat {boat}", flush=True)
    sim.Control(pb.ControlRequest(scene_id=scene, mode=pb.RUN_MODE_REAL_TIME, real_time_factor=1.0), metadata=metadata)

    frames = queue.Queue(maxsize=1)
    stream = sim.StreamHeightField(
        pb.StreamHeightFieldRequest(scene_id=scene, cell=0.05, rate=10.0, max_error=0.001, codec=pb.CODEC_SWPZ),
        metadata=metadata,
    )

    def read_frames():
        try:
            for f in stream:
                # Keep only the newest frame (the main loop may take one meanwhile).
                try:
                    frames.get_nowait()
                except queue.Empty:
                    pass
                frames.put(f)
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.CANCELLED:
                print(f"stream ended: {e.code().name}: {e.details()}", file=sys.stderr)

    reader = threading.Thread(target=read_frames, daemon=True)
    reader.start()

    start = time.monotonic()
    period = 1.0 / args.rate

    def poses():
        k = 0
        while True:
            due = start + k * period
            now = time.monotonic()
            if now - start >= args.seconds:
                return
            if due > now:
                time.sleep(due - now)
            yield pb.MoveObjectRequest(scene_id=scene, object_id=boat, pose=boat_pose(time.monotonic() - start))
            k += 1

    result = {}
    driver = threading.Thread(
        target=lambda: result.update(r=sim.StreamObjectPoses(poses(), metadata=metadata)), daemon=True
    )
    driver.start()
    peak = 0.0
    printed = 0
    while driver.is_alive():
        try:
            f = frames.get(timeout=0.5)
        except queue.Empty:
            continue
        heights = decode_frame(f)
        # Where the boat was when the frame was simulated (the scene started with the loop),
        # and a probe 0.15 m ahead of its bow: the hull is 0.5 m long.
        pose = boat_pose(f.time)
        hx = pose.position.x + 0.4 * math.cos(pose.angle)
        hy = pose.position.y + 0.4 * math.sin(pose.angle)
        sample = sim.SampleHeights(
            pb.SampleHeightsRequest(scene_id=scene, points=[pb.Vec2(x=hx, y=hy)]), metadata=metadata
        ).samples[0]
        wave = height_at(f, heights, hx, hy) - 0.3
        peak = max(peak, wave)
        print(
            f"t={f.time:6.2f} s  frame {f.sequence:4d} ({len(f.data):6d} B, dropped {f.dropped})  "
            f"wave ahead of the bow {wave * 1000:+7.1f} mm (SampleHeights now: {(sample.height - 0.3) * 1000:+7.1f} mm)",
            flush=True,
        )
        printed += 1
    driver.join()
    applied = result["r"].applied if "r" in result else 0
    stream.cancel()
    stats = sim.GetStats(pb.GetStatsRequest(scene_id=scene), metadata=metadata)
    sim.DeleteScene(pb.DeleteSceneRequest(scene_id=scene), metadata=metadata)
    print(
        f"poses applied {applied}, frames printed {printed}, peak wave ahead of the bow {peak * 1000:.1f} mm, "
        f"{stats.steps} steps, {stats.frames_sent} frames sent, {stats.frames_dropped} dropped",
        flush=True,
    )
    return 0 if printed > 0 and applied > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
