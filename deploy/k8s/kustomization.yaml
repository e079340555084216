# isowave on Kubernetes (issue 19): three GPU pods behind HAProxy. No namespace is set here: apply into the
# current one (kubectl apply -k deploy/k8s -n NS) or add "namespace: NS" below. See README.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - isowave-headless-service.yaml
  - isowave-statefulset.yaml
  - isowave-pdb.yaml
  - isowave-servicemonitor.yaml   # needs the prometheus-operator CRDs; remove this line without them
  - haproxy-deployment.yaml
  - haproxy-service.yaml

# haproxy.cfg becomes ConfigMap haproxy-config-<hash>; a changed file gives a new name, so the Deployment
# rolls its pods onto it (HAProxy reads its configuration at start only).
configMapGenerator:
  - name: haproxy-config
    files:
      - haproxy.cfg

labels:
  - pairs:
      app.kubernetes.io/part-of: isowave
