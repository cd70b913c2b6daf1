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
    [limits]
    max_scenes = 16
    max_message_bytes = 67108864
    [snapshots]
    dir = "/var/lib/swpd"
    every_seconds = 30.0
    restore = true
