# The head of a distributed run: launcher, replay, learner (with its evaluator), two
# local actors and the Zenoh bridge, as processes sharing the pod's /dev/shm (a memory
# emptyDir) for iceoryx2. Checkpoints, replay snapshots and actor state live on the
# PersistentVolumeClaim of the StatefulSet, so a restarted pod resumes
# (--resume-if-present). Remote actors (actors.yaml) connect to the Service
# `unload-head` on 7447. Requests come from measured RSS and CPU (docs/remote-and-kubernetes.md, "Kubernetes").
#
# GPU learner: build the image with `--features cuda`, set `device = "cuda"` in the
# config (ConfigMap below) and add `nvidia.com/gpu: 1` to the container's limits:
#   kubectl patch statefulset unload-head --type json -p \
#     '[{"op":"add","path":"/spec/template/spec/containers/0/resources/limits/nvidia.com~1gpu","value":1}]'
apiVersion: v1
kind: Service
metadata:
  name: unload-head
  labels: { app: unload-head }
spec:
  selector: { app: unload-head }
  ports:
    - { name: zenoh, port: 7447, targetPort: zenoh, protocol: TCP }
    - { name: metrics, port: 9101, targetPort: metrics, protocol: TCP }
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: unload-head
  labels: { app: unload-head }
spec:
  serviceName: unload-head
  replicas: 1
  selector: { matchLabels: { app: unload-head } }
  template:
    metadata:
      labels: { app: unload-head }
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9101"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 120
      containers:
        - name: head
          image: unload-rl:latest
          args:
            - train
            - --actors
            - "2"
            - --preset
            - quick
            - --out
            - /runs/run
            - --resume-if-present
            - --metrics-addr
            - 0.0.0.0:9101
            - --zenoh-listen
            - tcp/0.0.0.0:7447
          ports:
            - { name: zenoh, containerPort: 7447, protocol: TCP }
            - { name: metrics, containerPort: 9101, protocol: TCP }
          resources:
            requests: { cpu: "2", memory: 3Gi }
            limits: { memory: 8Gi }
          readinessProbe:
            tcpSocket: { port: zenoh }
            periodSeconds: 10
          volumeMounts:
            - { name: runs, mountPath: /runs }
            - { name: shm, mountPath: /dev/shm }
      volumes:
        - name: shm
          emptyDir: { medium: Memory, sizeLimit: 2Gi }
  volumeClaimTemplates:
    - metadata: { name: runs }
      spec:
        accessModes: [ReadWriteOnce]
        resources: { requests: { storage: 20Gi } }
