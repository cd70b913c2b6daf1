# The token clients send as `authorization: Bearer TOKEN` (swpd requires one to listen beyond
# loopback). Replace the value, or create the Secret instead of applying this file:
#   kubectl create secret generic swpd-token --from-literal=token="$(openssl rand -hex 32)"
apiVersion: v1
kind: Secret
metadata:
  name: swpd-token
  labels:
    app.kubernetes.io/name: swpd
type: Opaque
stringData:
  token: replace-me-with-a-long-random-token
