"""N simulators as one ``gymnasium.vector.VectorEnv``, stepped on Rust threads."""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core, spaces


class UnloadVectorEnv(VectorEnv):
    """``num_envs`` simulators, one Rust thread each, stepped with the GIL released.

    Takes the keywords of :class:`unload_gym.UnloadEnv` (but render_mode). Autoreset is
    Gymnasium 1.x's next-step mode: the step after a sub-environment terminates resets it
    (its action is ignored, its reward is 0). ``reset(seed=s)`` seeds sub-environment i
    with ``s + i``; the episodes after the first take training seeds from each
    sub-environment's own stream.

    ``step`` waits for every sub-environment, so one slow pick holds up the batch. The
    asynchronous pair, after EnvPool, does not: ``send(actions, env_ids)`` starts some
    sub-environments and ``recv()`` returns the first ``batch_size`` to finish, with
    their ids in ``info["env_id"]``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        scene: str = "paper",
        reward: str | None = None,
        observation=("rgb",),
        action: str = "discrete",
        batch_size: int | None = None,
    ):
        self._planes = spaces.check_planes(observation)
        self.num_envs = num_envs
        self.batch_size = num_envs if batch_size is None else batch_size
        if not 1 <= self.batch_size <= num_envs:
            raise ValueError(f"batch_size must be in 1..={num_envs}, got {batch_size}")
        self.single_observation_space = spaces.observation_space(self._planes)
        self.single_action_space = spaces.action_space(action)
        self._action = action
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.simulator = _core.VectorSimulator(
            num_envs,
            scene,
            reward,
            depth="depth" in self._planes,
            points="points" in self._planes,
        )
        self._masks = None

    def reset(self, *, seed=None, options: dict | None = None):
        if options:
            raise ValueError(f"reset takes no options, got {options!r}")
        seeded = seed[0] if isinstance(seed, (list, tuple)) and seed else seed
        super().reset(seed=None if seeded is None else spaces.seed_value(seeded))
        if seed is None:
            draws = self.np_random.integers(2**63, size=self.num_envs)
            seeds = [_core.training_seed(int(s)) for s in draws]
        elif isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"{len(seed)} seeds for {self.num_envs} environments")
            seeds = [spaces.seed_value(s) for s in seed]
        else:
            first = spaces.seed_value(seed)
            seeds = [spaces.seed_value(first + i) for i in range(self.num_envs)]
        raw, infos = self.simulator.reset(seeds)
        return self._observe(raw), self._merge(infos, self._masks)

    def step(self, actions):
        actions = np.asarray(actions)
        expected = (self.num_envs,) if self._action == "discrete" else (self.num_envs, 2)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        indices = [spaces.action_index(a, self._action) for a in actions]
        raw, rewards, terminated, infos = self.simulator.step(indices)
        return (
            self._observe(raw),
            np.asarray(rewards, np.float64),
            np.asarray(terminated, np.bool_),
            np.zeros(self.num_envs, np.bool_),
            self._merge(infos, self._masks),
        )

    def send(self, actions, env_ids=None) -> None:
        """Starts a step of sub-environments ``env_ids`` (default: all) and returns at once."""
        ids = range(self.num_envs) if env_ids is None else [int(i) for i in env_ids]
        indices = [spaces.action_index(a, self._action) for a in actions]
        self.simulator.send(indices, list(ids))

    def recv(self):
        """The first ``batch_size`` sub-environments sent to that finish: (obs, rewards,
        terminated, truncated, info), ordered as ``info["env_id"]``."""
        ids, raw, rewards, terminated, infos = self.simulator.recv(self.batch_size)
        n = len(ids)
        obs = spaces.observation(raw, self._planes, batch=n)
        masks = np.frombuffer(raw["mask"], np.uint8).reshape(n, -1)
        info = self._merge(infos, masks)
        info["env_id"] = np.asarray(ids)
        return (obs, np.asarray(rewards, np.float64), np.asarray(terminated, np.bool_),
                np.zeros(n, np.bool_), info)

    def action_masks(self) -> np.ndarray:
        """Which actions pick inside W_I, per sub-environment (bool, N x 4096)."""
        return self._masks.astype(bool)

    def _observe(self, raw: dict):
        self._masks = np.frombuffer(raw["mask"], np.uint8).reshape(self.num_envs, -1)
        return spaces.observation(raw, self._planes, batch=self.num_envs)

    def _merge(self, infos: list[dict], masks: np.ndarray) -> dict:
        merged: dict = {}
        for i, info in enumerate(infos):
            info["action_mask"] = masks[i].astype(bool)
            merged = self._add_info(merged, info, i)
        return merged
