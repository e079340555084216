# At most one isowave pod down at a time for voluntary disruptions (node drains, cluster upgrades): its datasets
# move to the next pod on HAProxy's consistent hash, which builds their trees on first use.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: isowave
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: isowave
      app.kubernetes.io/component: server
