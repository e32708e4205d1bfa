# natmo-server on Kubernetes: ConfigMap (flags), Deployment (gRPC probes, model volume),
# headless Service (clients balance round-robin over pod IPs: gRPC keeps long-lived
# HTTP/2 connections, which a ClusterIP would pin to one pod), PDB and HPA.
apiVersion: v1
kind: ConfigMap
metadata:
  name: natmo-server-config
  labels: {app: natmo-server}
data:
  natmo-server.toml: |
    listen = "0.0.0.0:50051"
    metrics-listen = "0.0.0.0:9464"
    model-dir = "/models"
    reload-interval = 10
    max-frames = 200000
    max-streams = 2048
    max-many-calls = 256
    max-queued-answers = 1024
    # The open streams' per-frame histories, together (~288 B a 30 Hz frame each until
    # the stream ends): half the 2Gi limit below, so a flood of long streams is refused
    # before the kernel kills the pod (the daemon itself takes ~150 MiB at 1,000 streams).
    max-stream-history-mb = 1024
    # Helpers for a message's members (0: none). With the 2-CPU limit below they cost
    # CPU and gained no p99 in the measurements (docs/PERFORMANCE.md, session 10); -1
    # would count the node's cores, not the pod's limit.
    scoring-threads = 0
    drain-seconds = 20
    log-level = "info"
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: natmo-server
  labels: {app: natmo-server}
spec:
  replicas: 2
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  selector:
    matchLabels: {app: natmo-server}
  template:
    metadata:
      labels: {app: natmo-server}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        fsGroup: 999
      containers:
        - name: natmo-server
          image: natmo:0.1.0
          args: ["--config", "/etc/natmo/natmo-server.toml"]
          env:
            # malloc on transparent huge pages, in one arena: a lower p99 and less CPU under load (docs/PERFORMANCE.md)
            - {name: GLIBC_TUNABLES, value: "glibc.malloc.hugetlb=1:glibc.malloc.arena_max=1"}
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9464}
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 10
          # Requests = limits, in whole CPUs: Guaranteed QoS, and under the kubelet's static CPU
          # manager policy cores of the daemon's own. Under a hostile load, a neighbour that takes
          # a core the streams need raises their p99 past 5 ms whatever the daemon's priority
          # (docs/RELIABILITY.md, Session 22); a limit above the request would also let CFS quota
          # throttle it mid-burst.
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          volumeMounts:
            - {name: config, mountPath: /etc/natmo, readOnly: true}
            - {name: models, mountPath: /models, readOnly: true}
      volumes:
        - name: config
          configMap: {name: natmo-server-config}
        - name: models
          persistentVolumeClaim: {claimName: natmo-models}
---
apiVersion: v1
kind: Service
metadata:
  name: natmo-server
  labels: {app: natmo-server}
spec:
  clusterIP: None
  selector: {app: natmo-server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: metrics, port: 9464, targetPort: metrics}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: natmo-server
spec:
  minAvailable: 1
  selector:
    matchLabels: {app: natmo-server}
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: natmo-server
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: natmo-server}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        # Of the 2-CPU request: out at 0.7 of a core a pod, while a burst still has headroom.
        target: {type: Utilization, averageUtilization: 35}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: natmo-models
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: {storage: 5Gi}
