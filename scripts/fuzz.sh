#!/usr/bin/env bash
# Fuzzes every decoder of bytes from another process or an earlier run (fuzz/src/targets.rs)
# with cargo-fuzz (libFuzzer, AddressSanitizer) on the nightly toolchain, each for
# SECONDS (default 600) or RUNS inputs, whichever ends first, with allocations above
# unload_fuzz::MAX_ALLOCATION (64 MiB) reported as findings. New inputs land in
# fuzz/corpus/TARGET, which is then minimized (cmin) and kept to 2 MiB besides the seeds
# and crash inputs (the test suite replays it); logs in target/fuzz-logs/.
#   scripts/fuzz.sh [SECONDS] [RUNS] [TARGET...]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
seconds=${1:-600}
runs=${2:-1000000}
shift $(( $# > 2 ? 2 : $# ))
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(zenoh_actor zenoh_learner weights replay_snapshot checkpoint_manifest checkpoint_tensors training_config)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
cd "$root"
# libtorch for the targets that link the learner (.cargo/config.toml is per workspace).
export LIBTORCH=${LIBTORCH:-$(sed -n 's/^LIBTORCH = "\(.*\)"/\1/p' .cargo/config.toml)}
export LD_LIBRARY_PATH="$LIBTORCH/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
mkdir -p target/fuzz-logs
failed=0
for t in "${targets[@]}"; do
  echo "fuzz: $t for ${seconds} s or ${runs} inputs"
  status=0
  cargo +nightly fuzz run --fuzz-dir fuzz/libfuzzer "$t" "fuzz/corpus/$t" -- \
    -max_total_time="$seconds" -runs="$runs" -malloc_limit_mb=64 -rss_limit_mb=2048 \
    -max_len=1048576 -print_final_stats=1 > "target/fuzz-logs/$t.log" 2>&1 || status=$?
  grep -E "^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb|SUMMARY|==[0-9]+==)" \
    "target/fuzz-logs/$t.log" || true
  # Keep what the corpus covers in few files, at most 300 of them and 2 MiB besides the
  # seeds and the crash and oom inputs (the largest go first): the corpora are committed.
  # cmin renames what it keeps: the seeds and the crash and oom inputs wait aside.
  kept=$(mktemp -d)
  find "fuzz/corpus/$t" -type f \( -name 'seed-*' -o -name 'crash-*' -o -name 'oom-*' \) -exec mv -t "$kept" {} +
  cargo +nightly fuzz cmin --fuzz-dir fuzz/libfuzzer "$t" "fuzz/corpus/$t" >> "target/fuzz-logs/$t.log" 2>&1 || true
  mv "$kept"/* "fuzz/corpus/$t"/ && rmdir "$kept"
  found() { find "fuzz/corpus/$t" -type f ! -name 'seed-*' ! -name 'crash-*' ! -name 'oom-*' -printf '%s %p\n'; }
  while [ "$(found | wc -l)" -gt 300 ] || [ "$(found | awk '{s+=$1} END {print s+0}')" -gt 2097152 ]; do
    rm "$(found | sort -n | tail -1 | cut -d' ' -f2-)"
  done
  echo "fuzz: $t corpus: $(ls "fuzz/corpus/$t" | wc -l) files, $(du -sh "fuzz/corpus/$t" | cut -f1)"
  if [ "$status" -ne 0 ]; then
    echo "fuzz: $t FAILED (exit $status): target/fuzz-logs/$t.log, inputs in fuzz/libfuzzer/artifacts/$t"
    failed=1
  fi
done
exit "$failed"
