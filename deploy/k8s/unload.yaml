# One training pod (single-process mode) scraped by Prometheus through annotations.
# iceoryx2 roles must share a node's shared memory, so multi-process roles go in one
# pod as containers sharing the `shm` volume below.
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
          args: ["train", "--single-process", "--preset", "quick", "--out", "/runs/quick", "--resume-if-present", "--metrics-addr", "0.0.0.0:9101"]
          ports: [{ containerPort: 9101, name: metrics }]
          resources: { requests: { cpu: "2", memory: 4Gi } }
          volumeMounts:
            - { name: runs, mountPath: /runs }
            - { name: shm, mountPath: /dev/shm }
      volumes:
        - { name: runs, persistentVolumeClaim: { claimName: unload-runs } }
        - { name: shm, emptyDir: { medium: Memory, sizeLimit: 4Gi } }
