apiVersion: 1
providers:
  - name: unload-rl
    folder: unload-rl
    type: file
    options:
      path: /var/lib/grafana/dashboards
