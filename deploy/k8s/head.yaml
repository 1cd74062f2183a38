# The head of a distributed run: launcher, replay, learner (with its evaluator), two
# local actors and the Zenoh bridge, as processes sharing the pod's /dev/shm (a memory
# emptyDir) for iceoryx2. Checkpoints, replay snapshots and actor state live on the
# PersistentVolumeClaim of the StatefulSet, so a restarted pod resumes
# (--resume-if-present). Remote actors (actors.yaml) connect to the Service
# `unload-head` on 7447 (QUIC over UDP, mutual TLS); the NetworkPolicy lets only the run's own pods
# (app: unload-actor, unload-learner) reach that port. Requests come from measured RSS
# and CPU (docs/remote-and-kubernetes.md, "Kubernetes").
#
# Credentials (docs/security.md): make them once, outside the cluster, and keep ca.key:
#   unload certs --out tls --first-id 100 --actors 32 --learner --head-name unload-head
#   kubectl create secret generic unload-head-tls \
#     --from-file=tls/ca.crt --from-file=tls/head.crt --from-file=tls/head.key
#   kubectl create secret generic unload-actor-tls --from-file=tls/ca.crt \
#     $(for i in $(seq 100 131); do echo --from-file=tls/actor-$i.crt --from-file=tls/actor-$i.key; done)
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
    - { name: zenoh, port: 7447, targetPort: zenoh, protocol: UDP }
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
            - quic/0.0.0.0:7447
            - --tls
            - /tls
          ports:
            - { name: zenoh, containerPort: 7447, protocol: UDP }
            - { name: metrics, containerPort: 9101, protocol: TCP }
          resources:
            requests: { cpu: "2", memory: 3Gi }
            limits: { memory: 8Gi }
          readinessProbe:
            tcpSocket: { port: metrics }
            periodSeconds: 10
          volumeMounts:
            - { name: runs, mountPath: /runs }
            - { name: shm, mountPath: /dev/shm }
            - { name: tls, mountPath: /tls, readOnly: true }
      volumes:
        - name: shm
          emptyDir: { medium: Memory, sizeLimit: 2Gi }
        - name: tls
          secret: { secretName: unload-head-tls, defaultMode: 0400 }
  volumeClaimTemplates:
    - metadata: { name: runs }
      spec:
        accessModes: [ReadWriteOnce]
        resources: { requests: { storage: 20Gi } }
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: unload-head
spec:
  podSelector: { matchLabels: { app: unload-head } }
  policyTypes: [Ingress]
  ingress:
    # Zenoh: the run's own remote roles only.
    - from:
        - podSelector: { matchLabels: { app: unload-actor } }
        - podSelector: { matchLabels: { app: unload-learner } }
      ports:
        - { port: 7447, protocol: UDP }
    # Metrics: any pod of the namespace (Prometheus).
    - from:
        - podSelector: {}
      ports:
        - { port: 9101, protocol: TCP }
