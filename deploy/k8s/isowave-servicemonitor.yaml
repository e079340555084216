# Prometheus (prometheus-operator) scrapes every isowave pod's /metrics through the headless Service's endpoints.
# /metrics needs the API token: the operator reads it from the same Secret the pods mount (same namespace).
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: isowave
  labels:
    app.kubernetes.io/name: isowave
    app.kubernetes.io/component: server
    # release: prometheus   # many Prometheus installs select ServiceMonitors by a label like this one
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: isowave
      app.kubernetes.io/component: server
  endpoints:
    - port: http
      path: /metrics
      scheme: http
      interval: 30s
      scrapeTimeout: 10s
      authorization:
        type: Bearer
        credentials:
          name: isowave-tokens
          key: token
      # prometheus-operator before v0.55 (no "authorization"): use instead
      # bearerTokenSecret:
      #   name: isowave-tokens
      #   key: token
      relabelings:
        - sourceLabels: [__meta_kubernetes_pod_name]
          targetLabel: instance
