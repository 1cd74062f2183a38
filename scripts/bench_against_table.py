"""The headline figures of scripts/bench_against.sh's runs, base against this build.

Usage: python3 scripts/bench_against_table.py [FILE ...]   (default runs/bench-against.jsonl)
Prints a markdown table: each figure's median per build (and its number of runs), the
ratio of the medians (this / base), the base build's own spread (its lowest and highest run over
its median: a ratio inside it is within the machine's noise) and whether higher or
lower is better. A figure one build lacks is listed as missing; the spread of a single
run is "-".
"""

import json
import statistics
import sys

# (bench, label, path into the result, "higher" or "lower" is better)
FIGURES = [
    ("sim", "paper scripted decisions/s", "paper.decisions_per_s", "higher"),
    ("sim", "mixed scripted decisions/s", "mixed.decisions_per_s", "higher"),
    ("sim", "messy scripted decisions/s", "messy.decisions_per_s", "higher"),
    ("sim", "paper random-in-W_I decisions/s", "paper.random_in_workspace.decisions_per_s", "higher"),
    ("replay", "inserts/s", "insert_per_s", "higher"),
    ("replay", "sample of 64, us", "sample64_us", "lower"),
    ("replay", "priority update of 64, us", "update64_us", "lower"),
    ("replay", "iceoryx2 transitions/s, 4 actors", "ipc_transitions_per_s", "higher"),
    ("replay", "iceoryx2 batches/s", "ipc_batches_per_s", "higher"),
    ("learner", "update, ms (width / 8)", "rust_update_ms", "lower"),
    ("learner", "action batch 1, ms", "rust_act_ms", "lower"),
    ("learner", "update / PyTorch's in the same run", "update_ratio", "lower"),
    ("learner", "action / PyTorch's in the same run", "act_ratio", "lower"),
    ("transport", "lz4 chunk 16 encode, us/transition", "rows[codec=lz4,chunk=16].encode_us_per_transition", "lower"),
    ("transport", "lz4 chunk 16 decode, us/transition", "rows[codec=lz4,chunk=16].decode_us_per_transition", "lower"),
    ("transport", "no codec chunk 16 decode, us/transition", "rows[codec=none,chunk=16].decode_us_per_transition", "lower"),
    ("transport", "iceoryx2 transitions/s", "iceoryx2_transitions_per_s", "higher"),
    ("transport", "Zenoh transitions/s", "zenoh_transitions_per_s", "higher"),
    ("system", "actor scaling, 2 actors / 1", "actor_scaling_efficiency.value", "higher"),
    ("system", "send share of an actor's time", "ipc_share.value", "lower"),
    ("system", "weights broadcast p50, ms", "weights_broadcast_p50_ms.value", "lower"),
    ("system", "publish call p50, ms", "weights_broadcast_p50_ms.publish_call_p50_ms", "lower"),
    ("system", "weights load, ms", "weights_broadcast_p50_ms.load_ms", "lower"),
    ("system", "idle replay, share of a core", "replay_alone.this_build.idle_core_share", "lower"),
    ("system", "send to insert p50, ms", "replay_alone.this_build.send_to_insert_p50_ms", "lower"),
    ("system", "updates/s multi / single, 1 actor", "training.multi_over_single.actors_1.updates_per_s", "higher"),
    ("system", "updates/s multi / single, 2 actors", "training.multi_over_single.actors_2.updates_per_s", "higher"),
    ("system", "replay ratio error", "replay_ratio_error.value", "lower"),
]


def lookup(result, path):
    value = result
    for part in path.split("."):
        if part.startswith("rows[") and isinstance(value, dict):
            wanted = dict(kv.split("=") for kv in part[5:-1].split(","))
            rows = value.get("rows", [])
            value = next(
                (r for r in rows if all(str(r.get(k)) == v for k, v in wanted.items())), None
            )
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            return None
    return value if isinstance(value, (int, float)) else None


def main():
    paths = sys.argv[1:] or ["runs/bench-against.jsonl"]
    runs = [json.loads(line) for path in paths for line in open(path) if line.strip()]
    print("| bench | figure | base, median (runs) | this, median (runs) | this / base | base's own spread | better |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for bench, label, key, better in FIGURES:
        values = {
            build: [
                v
                for r in runs
                if r["bench"] == bench and r["build"] == build
                for v in [lookup(r["result"], key)]
                if v is not None
            ]
            for build in ("base", "this")
        }
        if not any(r["bench"] == bench for r in runs):
            continue
        if not values["base"] or not values["this"]:
            print(f"| {bench} | {label} | missing in {'base' if not values['base'] else 'this'} | | | | {better} |")
            continue
        base = statistics.median(values["base"])
        ratio, spread = "-", "-"
        if base:
            ratio = f"{statistics.median(values['this']) / base:.2f}"
        if base and len(values["base"]) > 1:
            spread = f"{min(values['base']) / base:.2f} - {max(values['base']) / base:.2f}"
        shown = {b: f"{statistics.median(vs):.4g} ({len(vs)})" for b, vs in values.items()}
        row = [bench, label, shown["base"], shown["this"], ratio, spread, better]
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
