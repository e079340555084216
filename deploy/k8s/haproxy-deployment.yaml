# HAProxy, the public entry: TLS termination, then each dataset to one isowave pod (haproxy.cfg, mounted from
# the generated ConfigMap haproxy-config). Replicas are interchangeable: the servers' fixed ids give every replica
# the same dataset -> pod mapping.
#
# Secret isowave-tls (a kubernetes.io/tls Secret, e.g. from cert-manager) must exist first: see README.md.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: haproxy
  labels:
    app.kubernetes.io/name: haproxy
    app.kubernetes.io/component: proxy
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: haproxy
      app.kubernetes.io/component: proxy
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: haproxy
        app.kubernetes.io/component: proxy
    spec:
      # Open WebSockets are cut at hard-stop-after (30 s, haproxy.cfg) once the pod is told to stop; the
      # clients reconnect through another replica.
      terminationGracePeriodSeconds: 45
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 99    # the image's "haproxy" user
        runAsGroup: 99
        fsGroup: 99      # the certificate's files are group-readable (0440) by this group
        seccompProfile:
          type: RuntimeDefault
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: haproxy
                    app.kubernetes.io/component: proxy
      containers:
        - name: haproxy
          image: haproxy:2.6   # its default command: haproxy -W -db -f /usr/local/etc/haproxy/haproxy.cfg
          imagePullPolicy: IfNotPresent
          env:
            # haproxy.cfg builds the servers' names from these: isowave-N.isowave-headless.NS.svc.DOMAIN
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: CLUSTER_DOMAIN
              value: cluster.local
          ports:
            # Unprivileged ports in the container (the image runs as a non-root user); the Service maps 443 and 80.
            - name: https
              containerPort: 8443
              protocol: TCP
            - name: http
              containerPort: 8080
              protocol: TCP
            - name: stats
              containerPort: 8404
              protocol: TCP
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              memory: 512Mi
          readinessProbe:
            httpGet:
              path: /healthz
              port: stats
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: stats
            periodSeconds: 10
            failureThreshold: 6
          lifecycle:
            # Let the LoadBalancer take this replica out before HAProxy stops accepting (Kubernetes 1.30+).
            preStop:
              sleep:
                seconds: 5
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /usr/local/etc/haproxy
              readOnly: true
            - name: certs
              mountPath: /etc/haproxy/certs
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: haproxy-config   # kustomize appends the content hash
        - name: certs
          secret:
            secretName: isowave-tls
            defaultMode: 0440
            # HAProxy loads crt isowave.pem and, as the key is not in it, isowave.pem.key beside it.
            items:
              - key: tls.crt
                path: isowave.pem
              - key: tls.key
                path: isowave.pem.key
