# The `unload` binary with its libtorch, built the way a fresh machine builds it.
FROM rust:1.95-bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends python3-venv && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN ./scripts/setup.sh && cargo build --release --bin unload

FROM debian:bookworm-slim
COPY --from=build /src/target/release/unload /usr/local/bin/unload
# The rpath points here: keep libtorch at the same path.
COPY --from=build /src/.venv/lib/python3.11/site-packages/torch/lib /src/.venv/lib/python3.11/site-packages/torch/lib
ENTRYPOINT ["unload"]
