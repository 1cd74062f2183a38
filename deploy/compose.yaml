# A supervised multi-process run (launcher, replay, learner, 2 actors over iceoryx2
# shared memory in one container) with Prometheus and Grafana:
#   docker compose -f deploy/compose.yaml up
# Grafana on http://localhost:3000 (dashboard "unload-rl"), Prometheus on :9090.
# Prometheus shares the training container's network namespace, so the loopback
# addresses in /runs/quick/prometheus-targets.json are reachable from it.
services:
  train:
    build: { context: .., dockerfile: deploy/Dockerfile }
    command: ["train", "--actors", "2", "--preset", "quick", "--out", "/runs/quick", "--resume-if-present", "--metrics-addr", "127.0.0.1:9101"]
    shm_size: 4gb
    volumes: ["runs:/runs"]
    ports: ["9090:9090", "3000:3000"]
  prometheus:
    image: prom/prometheus:v2.55.1
    network_mode: "service:train"
    volumes: ["./prometheus.yml:/etc/prometheus/prometheus.yml:ro", "runs:/runs:ro"]
  grafana:
    image: grafana/grafana:11.3.0
    network_mode: "service:train"
    environment: { GF_AUTH_ANONYMOUS_ENABLED: "true", GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer }
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
volumes:
  runs: {}
