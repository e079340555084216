# Three isowave pods, isowave-0..2, each with one GPU and its own data volume (volumeClaimTemplates: the claim
# data-isowave-N stays with pod isowave-N across restarts and reschedules). HAProxy (haproxy.cfg) sends each
# dataset to one pod by consistent hashing on ?dataset=, so a dataset's render tree is built and held once, not
# three times; every volume must therefore hold every dataset (a pod that is down hands its datasets to the next).
#
# Secret isowave-tokens (keys "token", "admin-token") must exist first: see README.md.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: isowave
  labels:
    app.kubernetes.io/name: isowave
    app.kubernetes.io/component: server
spec:
  serviceName: isowave-headless
  replicas: 3   # haproxy.cfg names isowave-0..2 with ids 1..3: change both together
  # Start (and scale) all pods at once: each builds its trees at start-up, and none needs another. Rolling
  # updates still replace one pod at a time, highest ordinal first.
  podManagementPolicy: Parallel
  updateStrategy:
    type: RollingUpdate
  selector:
    matchLabels:
      app.kubernetes.io/name: isowave
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: isowave
        app.kubernetes.io/component: server
      annotations:
        # For a Prometheus that discovers pods by annotation (no operator). Its scrape job must still send the
        # token (authorization.credentials_file), since /metrics needs it.
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # Covers preStop (15 s) + --drain-timeout (30 s) + 15 s for the last frames and the exit; past it the
      # kubelet sends SIGKILL.
      terminationGracePeriodSeconds: 60
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the image's "isowave" user (deploy/Containerfile)
        runAsGroup: 10001
        fsGroup: 10001     # the Secret's files are group-readable (0440) by this group
        seccompProfile:
          type: RuntimeDefault
      affinity:
        podAntiAffinity:
          # One pod per node where the cluster allows it (a node loss then costs one pod, not two).
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: isowave
                    app.kubernetes.io/component: server
      tolerations:
        # GPU nodes are often tainted so that only GPU pods land on them.
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: isowave
          # Built from deploy/Containerfile (ENTRYPOINT isowave) with --build-arg CUDA=1: the default build is the
          # CPU backend only. Pin a digest in production.
          image: isowave:latest
          imagePullPolicy: IfNotPresent
          args:
            - serve
            - --listen
            - 0.0.0.0:8080
            - --data-dir
            - /data
            - --instance
            - $(POD_NAME)
            # HAProxy's pods reach isowave from the pod network; its X-Forwarded-For names the client for the
            # wrong-token throttle. Use your cluster's pod CIDR (e.g. 10.244.0.0/16 with flannel,
            # 10.42.0.0/16 on k3s, 192.168.0.0/16 with Calico's default).
            - --trusted-proxy
            - 10.0.0.0/8
            - --token-file
            - /etc/isowave/token
            - --admin-token-file
            - /etc/isowave/admin-token
            - --drain-timeout
            - "30"
            # The public name HAProxy passes on in Host (the server refuses unknown names against DNS
            # rebinding; pod IPs, as the kubelet's and Prometheus' requests carry, always pass).
            - --allow-host
            - isowave.example.com
            # Where deploy/Containerfile puts the web client (its CMD says so too; these args replace its CMD).
            - --web-root
            - /usr/share/isowave/web
            # - --threads
            # - "8"   # with a CPU limit: the server otherwise starts a render thread per core of the node
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # The CUDA driver's JIT cache (the root file system is read-only).
            - name: CUDA_CACHE_PATH
              value: /var/cache/isowave/cuda
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          resources:
            requests:
              cpu: "4"
              memory: 12Gi   # --memory-budget (8 GiB by default) + frames in flight + the process itself
            limits:
              memory: 16Gi
              nvidia.com/gpu: 1
              # A MIG slice instead of a whole GPU (NVIDIA GPU operator, "mixed" MIG strategy):
              # nvidia.com/mig-1g.10gb: 1
              # and pass --gpu-memory-budget below the slice's memory if "auto" (80% of free) is too much.
          # Trees are built at start-up: /api/health answers 503 "starting" until they are, then 200 "ready".
          # 10 s x 180 = 30 minutes before the kubelet gives up and restarts the pod.
          startupProbe:
            httpGet:
              path: /api/health
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 180
          # Out of the Service's endpoints (and so out of DNS, and of HAProxy) while not 200: "draining" too.
          readinessProbe:
            httpGet:
              path: /api/health
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
            successThreshold: 1
          # Liveness is a TCP connect, not /api/health: a draining pod answers 503 by design and must not be
          # killed for it; a wedged process that stops accepting still fails this.
          livenessProbe:
            tcpSocket:
              port: http
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            # The server drains on SIGTERM by itself, so preStop only waits: the pod leaves the endpoints at
            # once when it is deleted, its DNS record goes within the record TTL (5 s with CoreDNS), and HAProxy's
            # resolver takes it out of the hash (hold nx 5s) before SIGTERM makes it refuse new sessions.
            # A native sleep action (Kubernetes 1.30+, no binary needed in the image); on older clusters use
            # exec: {command: ["sleep", "15"]} (the Debian-based image has sleep). Starting the drain here instead
            # would need POST /api/admin/drain with the admin token: httpGet hooks only send GET, and the image
            # has no curl; SIGTERM starts the same drain.
            preStop:
              sleep:
                seconds: 15
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
              readOnly: true
            - name: tokens
              mountPath: /etc/isowave
              readOnly: true
            - name: cache
              mountPath: /var/cache/isowave
      volumes:
        - name: tokens
          secret:
            secretName: isowave-tokens
            defaultMode: 0440
            items:
              - key: token
                path: token
              - key: admin-token
                path: admin-token
        - name: cache
          emptyDir:
            sizeLimit: 1Gi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: isowave
      spec:
        accessModes: ["ReadWriteOnce"]
        # storageClassName: fast-ssd
        resources:
          requests:
            storage: 50Gi
