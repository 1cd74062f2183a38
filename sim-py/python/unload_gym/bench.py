"""Decisions per second driven from Python (run by ``unload bench python``, which adds
the Rust-only baseline of ``unload bench sim`` from the same run).

``python -m unload_gym.bench --episodes 5 --seed 0 --steps 150 --json`` prints:
- ``single``: per policy, the median decisions/s of whole episodes of one env (a fresh
  env per episode, seeds seed, seed + 1, ...: the episodes ``unload bench sim`` plays),
  and the most a vector of 2 stepped together could gain with these decision times;
- ``vector``: for N = 1, 2 and the core count, decisions/s over ``steps`` steps per
  sub-environment of random picks in W_I: an ``UnloadVectorEnv`` of N stepped together
  (``step``) and asynchronously (``send``/``recv`` of one at a time), and N separate
  ``UnloadEnv`` stepped one after another; and the vector stepped together with the
  scripted policy, whose decisions take about equal time. Each is the median of
  ``repeats`` runs, interleaved.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from . import Policy, UnloadEnv, UnloadVectorEnv


def single(kind: str, episodes: int, seed: int) -> dict:
    rates, picks, times = [], [], []
    for e in range(episodes):
        env, policy = UnloadEnv(), Policy(kind, seed + e)
        start = time.perf_counter()
        env.reset(seed=seed + e)
        steps, terminated = 0, False
        while not terminated:
            action = policy.act(env)
            before = time.perf_counter()
            _, _, terminated, _, info = env.step(action)
            times.append(time.perf_counter() - before)
            steps += 1
        rates.append(steps / (time.perf_counter() - start))
        picks.append(info["picks"])
    return {
        "decisions_per_s": statistics.median(rates),
        "picks": picks,
        "sync_ceiling_2_vs_1": sync_ceiling(times),
    }


def sync_ceiling(times: list[float]) -> float:
    """The most a vector of 2 stepped together can gain over 1 when its decisions take
    these times: 2 mean / E[max of two], with no overhead at all."""
    pairs = [max(a, b) for a in times for b in times]
    return 2 * statistics.fmean(times) / statistics.fmean(pairs)


def vector(n: int, steps: int, seed: int, kind: str = "random-safe") -> float:
    vec, policy = UnloadVectorEnv(n), Policy(kind, seed)
    vec.reset(seed=seed)
    decisions, ended = 0, [False] * n
    start = time.perf_counter()
    for _ in range(steps):
        decisions += n - sum(ended)
        _, _, terminated, _, _ = vec.step(policy.act_vector(vec))
        ended = list(terminated)
    return decisions / (time.perf_counter() - start)


def asynchronous(n: int, steps: int, seed: int) -> float:
    """send / recv one sub-environment at a time: each goes on as soon as it is done."""
    vec, policy = UnloadVectorEnv(n, batch_size=1), Policy("random-safe", seed)
    vec.reset(seed=seed)
    vec.send(policy.act_vector(vec))
    decisions, ended = 0, [False] * n
    start = time.perf_counter()
    for _ in range(n * steps):
        _, _, terminated, _, info = vec.recv()
        env_id = int(info["env_id"][0])
        decisions += not ended[env_id]
        ended[env_id] = bool(terminated[0])
        vec.send(policy.act_vector(vec, [env_id]), [env_id])
    return decisions / (time.perf_counter() - start)


def separate(n: int, steps: int, seed: int) -> float:
    envs = [UnloadEnv() for _ in range(n)]
    policies = [Policy("random-safe", seed + i) for i in range(n)]
    for i, env in enumerate(envs):
        env.reset(seed=seed + i)
    start = time.perf_counter()
    for _ in range(steps):
        for env, policy in zip(envs, policies):
            if env.step(policy.act(env))[2]:
                env.reset()
    return n * steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=150, help="vector steps per N")
    parser.add_argument("--repeats", type=int, default=3, help="vector runs per figure (median)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if min(args.episodes, args.steps, args.repeats) < 1:
        parser.error("--episodes, --steps and --repeats must be at least 1")
    cores = os.cpu_count() or 1
    modes = {
        "vector_decisions_per_s": lambda n: vector(n, args.steps, args.seed),
        "async_decisions_per_s": lambda n: asynchronous(n, args.steps, args.seed),
        "separate_decisions_per_s": lambda n: separate(n, args.steps, args.seed),
        "scripted_vector_decisions_per_s": lambda n: vector(n, args.steps, args.seed, "scripted"),
    }
    sizes = sorted({1, 2, cores})
    # Interleaved repeats, so that a slow spell of the machine hits every figure alike.
    runs = {(n, mode): [] for n in sizes for mode in modes}
    for _ in range(args.repeats):
        for n in sizes:
            for mode, measure in modes.items():
                runs[(n, mode)].append(measure(n))
    report = {
        "single": {k: single(k, args.episodes, args.seed) for k in ("random-safe", "scripted")},
        "vector": [
            {"num_envs": n, **{m: statistics.median(runs[(n, m)]) for m in modes}}
            for n in sizes
        ],
        "repeats": args.repeats,
        "steps": args.steps,
    }
    print(json.dumps(report) if args.json else json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
