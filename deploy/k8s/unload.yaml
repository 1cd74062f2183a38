# One training pod running the supervised multi-process run (launcher, replay, learner
# and actors as processes sharing the pod's /dev/shm, a memory emptyDir). Kubernetes
# restarts the pod if the launcher itself dies; --resume-if-present continues from the
# volume. The launcher's own endpoint (port 9101) is scraped through annotations; a
# Prometheus in the pod (or with the volume mounted) can use
# /runs/quick/prometheus-targets.json to scrape every role.
apiVersion: v1
kind: PersistentVolumeClaim
metadata: { name: unload-runs }
spec:
  accessModes: [ReadWriteOnce]
  resources: { requests: { storage: 20Gi } }
---
apiVersion: apps/v1
kind: Deployment
metadata: { name: unload-train, labels: { app: unload-train } }
spec:
  replicas: 1
  selector: { matchLabels: { app: unload-train } }
  template:
    metadata:
      labels: { app: unload-train }
      annotations: { prometheus.io/scrape: "true", prometheus.io/port: "9101", prometheus.io/path: /metrics }
    spec:
      containers:
        - name: train
          image: unload-rl:latest
          args: ["train", "--actors", "2", "--preset", "quick", "--out", "/runs/quick", "--resume-if-present", "--metrics-addr", "0.0.0.0:9101"]
          ports: [{ containerPort: 9101, name: metrics }]
          resources: { requests: { cpu: "2", memory: 4Gi } }
          volumeMounts:
            - { name: runs, mountPath: /runs }
            - { name: shm, mountPath: /dev/shm }
      volumes:
        - { name: runs, persistentVolumeClaim: { claimName: unload-runs } }
        - { name: shm, emptyDir: { medium: Memory, sizeLimit: 4Gi } }
