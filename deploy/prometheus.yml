# Scrapes every role of a launched run (`unload train --actors N --out DIR`): the
# launcher lists each role's /metrics endpoint, labelled `role` (launcher, replay,
# learner, actor) and `actor` (id), in DIR/prometheus-targets.json, rewritten when a
# restarted role comes back on a new port. No hand-written target list.
global:
  scrape_interval: 5s
scrape_configs:
  - job_name: unload
    file_sd_configs:
      - files: ["/runs/quick/prometheus-targets.json"]
        refresh_interval: 5s
