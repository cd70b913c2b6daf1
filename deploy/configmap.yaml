# swpd's configuration (docs/daemon.md#configuration), mounted at /etc/swpd/swpd.toml.
apiVersion: v1
kind: ConfigMap
metadata:
  name: swpd
  labels:
    app.kubernetes.io/name: swpd
data:
  swpd.toml: |
    listen = "0.0.0.0:50051"
    metrics_listen = "0.0.0.0:9090"
    backend = "auto"
    demo = ""
    shutdown_grace_seconds = 25.0
    # Sized so the memory budget (docs/daemon.md "Memory budget"; swpd logs it at start) fits
    # the pod's 16Gi memory limit, shared memory included (tests/deploy.rs checks it).
    [limits]
    max_scenes = 16
    max_requests = 16
    max_message_bytes = 67108864
    max_frame_cells = 1048576
    [shm]
    max_subscribers = 2
    [snapshots]
    dir = "/var/lib/swpd"
    every_seconds = 30.0
    restore = true
