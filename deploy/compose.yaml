# Single-process training with Prometheus and Grafana:
#   docker compose -f deploy/compose.yaml up train prometheus grafana
# Multi-process (replay service, learner, actors over iceoryx2 shared memory):
#   docker compose -f deploy/compose.yaml --profile ipc up
# Grafana on http://localhost:3000 (dashboard "unload-rl"), Prometheus on :9090.
x-unload: &unload
  build: { context: .., dockerfile: deploy/Dockerfile }
  volumes: ["runs:/runs", "iceoryx2:/tmp/iceoryx2"]
services:
  train:
    <<: *unload
    command: ["train", "--single-process", "--preset", "quick", "--out", "/runs/quick", "--resume-if-present", "--metrics-addr", "0.0.0.0:9101"]
  # iceoryx2 needs one host IPC namespace and shared /dev/shm and /tmp/iceoryx2: the
  # learner and actors join the replay container's network and IPC namespaces.
  replay:
    <<: *unload
    command: ["replay", "--metrics-addr", "0.0.0.0:9100"]
    ipc: shareable
    shm_size: 4gb
    profiles: ["ipc"]
  learner:
    <<: *unload
    command: ["learner", "--preset", "quick", "--out", "/runs/ipc", "--metrics-addr", "0.0.0.0:9102"]
    ipc: "service:replay"
    network_mode: "service:replay"
    profiles: ["ipc"]
  actor-0:
    <<: *unload
    command: ["actor", "--preset", "quick", "--weights", "/runs/ipc/weights.bin", "--id", "0", "--seed", "0", "--metrics-addr", "0.0.0.0:9103"]
    ipc: "service:replay"
    network_mode: "service:replay"
    profiles: ["ipc"]
  actor-1:
    <<: *unload
    command: ["actor", "--preset", "quick", "--weights", "/runs/ipc/weights.bin", "--id", "1", "--seed", "1", "--metrics-addr", "0.0.0.0:9104"]
    ipc: "service:replay"
    network_mode: "service:replay"
    profiles: ["ipc"]
  prometheus:
    image: prom/prometheus:v2.55.1
    volumes: ["./prometheus.yml:/etc/prometheus/prometheus.yml:ro"]
    ports: ["9090:9090"]
  grafana:
    image: grafana/grafana:11.3.0
    environment: { GF_AUTH_ANONYMOUS_ENABLED: "true", GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer }
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports: ["3000:3000"]
volumes:
  runs: {}
  iceoryx2: {}
