# Training with Prometheus and Grafana: `docker compose -f deploy/compose.yaml up`.
# Grafana on http://localhost:3000 (dashboard "unload-rl"), Prometheus on :9090.
services:
  train:
    build: { context: .., dockerfile: deploy/Dockerfile }
    command: ["train", "--single-process", "--preset", "quick", "--out", "/runs/quick", "--metrics-addr", "0.0.0.0:9101"]
    volumes: ["runs:/runs"]
    ports: ["9101:9101"]
  # The replay as its own process; actors and learners on the same host reach it over
  # iceoryx2 shared memory, so they share its IPC namespace and /tmp/iceoryx2.
  replay:
    build: { context: .., dockerfile: deploy/Dockerfile }
    command: ["replay", "--metrics-addr", "0.0.0.0:9100"]
    ipc: shareable
    shm_size: 4gb
    volumes: ["runs:/runs", "iceoryx2:/tmp/iceoryx2"]
    ports: ["9100:9100"]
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
