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
