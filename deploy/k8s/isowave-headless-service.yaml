# The headless Service the StatefulSet names in serviceName: it gives each pod a stable DNS name,
# isowave-N.isowave-headless.<namespace>.svc.cluster.local, which HAProxy resolves (haproxy.cfg). No cluster IP:
# clients never balance through it; HAProxy hashes the dataset to a pod itself.
apiVersion: v1
kind: Service
metadata:
  name: isowave-headless
  labels:
    app.kubernetes.io/name: isowave
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  # Only ready pods get a DNS record: a pod still building its trees, or one being deleted, drops out of DNS, and
  # HAProxy's resolver takes it out of the hash (its health check does too, on the 503 "starting"/"draining").
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: isowave
    app.kubernetes.io/component: server
  ports:
    - name: http   # the ServiceMonitor scrapes this port by name
      port: 8080
      targetPort: http
      protocol: TCP
