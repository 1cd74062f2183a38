# Scrapes every unload-rl role. Each role serves /metrics on its --metrics-addr.
global:
  scrape_interval: 5s
scrape_configs:
  - job_name: unload-train      # `unload train --single-process --metrics-addr 0.0.0.0:9101`
    static_configs:
      - targets: ["train:9101"]
  - job_name: unload-replay     # `unload replay --metrics-addr 0.0.0.0:9100`
    static_configs:
      - targets: ["replay:9100"]
  - job_name: unload-learner    # `unload learner --metrics-addr 0.0.0.0:9102`
    static_configs:
      - targets: ["replay:9102"]
  - job_name: unload-actors     # `unload actor --metrics-addr 0.0.0.0:9103`
    static_configs:
      - targets: ["replay:9103", "replay:9104"]
