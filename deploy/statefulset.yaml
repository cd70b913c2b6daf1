# swpd instances, one per GPU node: a StatefulSet, so that each pod keeps its name and its
# snapshot volume across restarts and restores the scenes it had (docs/deploy.md).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: swpd
  labels:
    app.kubernetes.io/name: swpd
spec:
  serviceName: swpd
  replicas: 2
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app.kubernetes.io/name: swpd
  template:
    metadata:
      labels:
        app.kubernetes.io/name: swpd
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      # swpd drains within shutdown_grace_seconds (25 s in the ConfigMap): health turns
      # NOT_SERVING, every scene is saved, streams end with UNAVAILABLE.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: swpd
          image: swpd:latest
          imagePullPolicy: IfNotPresent
          # No `command` or `args`: the image's ENTRYPOINT runs swpd with --config
          # /etc/swpd/swpd.toml, where the ConfigMap is mounted.
          env:
            - name: SWPD_TOKEN
              valueFrom:
                secretKeyRef:
                  name: swpd-token
                  key: token
            # The NVIDIA container toolkit mounts the driver's Vulkan ICD for `graphics`.
            - name: NVIDIA_DRIVER_CAPABILITIES
              value: compute,graphics,utility
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9090
          # Kubernetes' native gRPC probes against grpc.health.v1 (no token needed): the
          # overall status "" turns NOT_SERVING at SIGTERM.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "4"
              memory: 8Gi
            limits:
              # Above the ConfigMap's memory budget (swpd logs it at start), shared memory
              # included: a memory-backed /dev/shm counts against this limit.
              memory: 16Gi
              nvidia.com/gpu: 1
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/swpd
              readOnly: true
            - name: snapshots
              mountPath: /var/lib/swpd
            # Shared memory for renderers in the same pod (iceoryx2 height maps), and /tmp for
            # the Vulkan loader's runtime directory.
            - name: shm
              mountPath: /dev/shm
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: config
          configMap:
            name: swpd
        - name: shm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: snapshots
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
