# Remote actors: each replica joins the head over mutual TLS (Service unload-head:7447),
# takes the run's config and weights from it and sends its transitions; no shared
# memory. Pod unload-actor-K is actor 100 + K and presents certificate actor-(100 + K)
# from the Secret unload-actor-tls (made with the head's, see head.yaml): the head lets
# it send only as that id. `kubectl scale statefulset/unload-actor --replicas=32` scales
# collection across nodes (within the certificates made, and the head's
# replay.service.max_actors); Kubernetes restarts a dead actor pod, and it rejoins.
# Every actor pod can read every actor key of the Secret: for one key per pod, give each
# id a Secret (or a CSI driver such as cert-manager's) of its own. Requests come from
# measured RSS and CPU (docs/remote-and-kubernetes.md, "Kubernetes").
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: unload-actor
  labels: { app: unload-actor }
spec:
  serviceName: unload-actor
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
              exec unload actor --zenoh-connect quic/unload-head:7447 --tls /tls
              --id $((100 + ${POD_NAME##*-}))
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
          volumeMounts:
            - { name: tls, mountPath: /tls, readOnly: true }
      volumes:
        - name: tls
          secret: { secretName: unload-actor-tls, defaultMode: 0400 }
