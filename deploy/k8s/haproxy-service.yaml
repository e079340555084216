# The public address: 443 (TLS, to HAProxy's 8443) and 80 (redirects to https).
apiVersion: v1
kind: Service
metadata:
  name: haproxy
  labels:
    app.kubernetes.io/name: haproxy
    app.kubernetes.io/component: proxy
spec:
  type: LoadBalancer   # or NodePort where the cluster has no load balancer
  # Keep the client's source address (no SNAT to a node): HAProxy puts it in X-Forwarded-For, and isowave's
  # wrong-token throttle and per-client limits count by it. Traffic goes only to nodes with a HAProxy pod.
  externalTrafficPolicy: Local
  selector:
    app.kubernetes.io/name: haproxy
    app.kubernetes.io/component: proxy
  ports:
    - name: https
      port: 443
      targetPort: https
      protocol: TCP
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
