# A headless Service: each swpd pod gets a stable DNS name
# (swpd-0.swpd.NAMESPACE.svc.cluster.local), which is how a game server reaches the instance
# that holds its scene (docs/deploy.md).
apiVersion: v1
kind: Service
metadata:
  name: swpd
  labels:
    app.kubernetes.io/name: swpd
spec:
  clusterIP: None
  # The names resolve while a pod drains (readiness fails at SIGTERM), so game servers can
  # still reach it to save or move their scenes.
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: swpd
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
