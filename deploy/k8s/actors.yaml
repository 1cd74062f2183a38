# Remote actors: each replica joins the head over Zenoh (Service unload-head:7447),
# takes the run's config and weights from it and sends its transitions; no shared
# memory. `kubectl scale deployment/unload-actor --replicas=32` scales collection
# across nodes; Kubernetes restarts a dead actor pod, and it rejoins. Ids must be
# unique: each pod derives one from its name (1000 + a hash), and the head refuses a
# duplicate (the pod then retries until the other one's id is freed or it exits and is
# restarted). Requests come from measured RSS and CPU (docs/remote-and-kubernetes.md, "Kubernetes").
apiVersion: apps/v1
kind: Deployment
metadata:
  name: unload-actor
  labels: { app: unload-actor }
spec:
  replicas: 2
  selector: { matchLabels: { app: unload-actor } }
  template:
    metadata:
      labels: { app: unload-actor }
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      containers:
        - name: actor
          image: unload-rl:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec unload actor --zenoh-connect tcp/unload-head:7447
              --id $((1000 + $(echo "$POD_NAME" | cksum | cut -d' ' -f1) % 1000000))
              --seed 0 --state /tmp/actor.json
              --metrics-addr 0.0.0.0:9100 --advertise-host "$POD_IP" --wait-s 600
          env:
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
            - name: POD_IP
              valueFrom: { fieldRef: { fieldPath: status.podIP } }
          ports:
            - { name: metrics, containerPort: 9100, protocol: TCP }
          resources:
            requests: { cpu: "1", memory: 512Mi }
            limits: { memory: 2Gi }
