"""N simulators as one ``gymnasium.vector.VectorEnv``, stepped on Rust threads."""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core, spaces


class UnloadVectorEnv(VectorEnv):
    """``num_envs`` simulators, one Rust thread each, stepped with the GIL released.

    Takes the keywords of :class:`unload_gym.UnloadEnv` (but render_mode; its aim applies,
    ``reachable`` is the single env's). Autoreset is
    Gymnasium 1.x's next-step mode: the step after a sub-environment terminates resets it
    (its action is ignored, its reward is 0). ``reset(seed=s)`` seeds sub-environment i
    with ``s + i`` (or ``seed[i]`` from a list); the episodes after the first take
    training seeds from each sub-environment's own stream.

    ``step`` waits for every sub-environment, so one slow pick holds up the batch. The
    asynchronous pair, after EnvPool, does not: ``send(actions, env_ids)`` starts some
    sub-environments and ``recv()`` returns the first ``batch_size`` to finish (or all
    that are stepping, if fewer): observation, reward and terminated rows in the order
    of ``info["env_id"]``, the other info keys per sub-environment as ``step`` gives
    them (``_key`` marks those received). ``reset`` finishes and drops any step sent
    and not received. One env serves one Python thread at a time, and it does not
    survive a fork: make it in the process that uses it.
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
        approaches=None,
        mask_failed: bool = False,
        reach_check: bool = False,
        aim: str = "none",
    ):
        num_envs = spaces.integer(num_envs, "num_envs")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        planes = spaces.check_planes(observation)
        simulator = _core.VectorSimulator(
            num_envs,
            scene,
            reward,
            depth="depth" in planes,
            points="points" in planes,
            approaches=spaces.approach_names(approaches),
            mask_failed=spaces.flag(mask_failed, "mask_failed"),
            reach_check=spaces.flag(reach_check, "reach_check"),
            aim=spaces.name(aim, "aim"),
        )
        #: The approaches, one channel of the action each, in channel order.
        self.approaches = tuple(simulator.approaches)
        self._planes, self.single_observation_space, self.single_action_space = (
            spaces.spaces_of(observation, action, len(self.approaches))
        )
        self.num_envs = num_envs
        self.batch_size = num_envs if batch_size is None else spaces.integer(batch_size, "batch_size")
        if not 1 <= self.batch_size <= num_envs:
            raise ValueError(f"batch_size must be in 1..={num_envs}, got {batch_size}")
        self._action = action
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._simulator = simulator
        self._masks = np.zeros((num_envs, _core.NUM_ACTIONS), np.uint8)

    @property
    def simulator(self):
        """The Rust vector behind the env (for :class:`unload_gym.Policy`)."""
        if self._simulator is None:
            raise RuntimeError("the vector env is closed")
        return self._simulator

    def reset(self, *, seed=None, options: dict | None = None):
        if options:
            raise ValueError(f"reset takes no options, got {options!r}")
        seeds = self._seeds(seed)
        raw, infos = self.simulator.reset(seeds)
        return self._observe(raw), self._merge(infos, range(self.num_envs))

    def step(self, actions):
        actions = np.asarray(actions)
        parts = 2 if len(self.approaches) == 1 else 3
        expected = (self.num_envs,) if self._action == "discrete" else (self.num_envs, parts)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        indices = [spaces.action_index(a, self._action, len(self.approaches)) for a in actions]
        raw, rewards, terminated, infos = self.simulator.step(indices)
        return (
            self._observe(raw),
            np.asarray(rewards, np.float64),
            np.asarray(terminated, np.bool_),
            np.zeros(self.num_envs, np.bool_),
            self._merge(infos, range(self.num_envs)),
        )

    def send(self, actions, env_ids=None) -> None:
        """Starts a step of sub-environments ``env_ids`` (default: all) and returns at once."""
        if env_ids is None:
            ids = list(range(self.num_envs))
        else:
            ids = [spaces.integer(i, "an env id") for i in np.asarray(env_ids).reshape(-1)]
        actions = list(actions) if np.ndim(actions) else [actions]
        indices = [spaces.action_index(a, self._action, len(self.approaches)) for a in actions]
        self.simulator.send(indices, ids)

    def recv(self):
        """The first ``batch_size`` sub-environments sent to that finish: (obs, rewards,
        terminated, truncated, info), rows in the order of ``info["env_id"]``."""
        ids, raw, rewards, terminated, infos = self.simulator.recv(self.batch_size)
        n = len(ids)
        obs = spaces.observation(raw, self._planes, batch=n)
        masks = np.frombuffer(raw["mask"], np.uint8).reshape(n, -1)
        self._masks[ids] = masks
        info = self._merge(infos, ids)
        info["env_id"] = np.asarray(ids)
        return (obs, np.asarray(rewards, np.float64), np.asarray(terminated, np.bool_),
                np.zeros(n, np.bool_), info)

    def action_masks(self) -> np.ndarray:
        """Which Discrete actions pick inside W_I, per sub-environment (bool, N x 4096 per
        approach), as of each one's last reset, step or receive."""
        return np.tile(self._masks.astype(bool), (1, len(self.approaches)))

    def close_extras(self, **kwargs) -> None:
        """Stops the simulator threads (after their current step)."""
        self._simulator = None

    def _seeds(self, seed) -> list[int]:
        """One seed per sub-environment from ``reset``'s ``seed``, seeding the env's
        generator (which draws the seeds not given) with the first."""
        if seed is None or isinstance(seed, (int, np.integer)):
            first = None if seed is None else spaces.seed_value(seed)
            given = [None if first is None else first + i for i in range(self.num_envs)]
            if first is not None and given[-1] >= 2**64:
                raise ValueError(
                    f"seed {first} + {self.num_envs - 1} (one per environment) passes 2**64 - 1"
                )
        else:
            given = [None if s is None else spaces.seed_value(s) for s in list(seed)]
            if len(given) != self.num_envs:
                raise ValueError(f"{len(given)} seeds for {self.num_envs} environments")
        super().reset(seed=given[0])
        return [
            s if s is not None else _core.training_seed(int(self.np_random.integers(2**63)))
            for s in given
        ]

    def _observe(self, raw: dict):
        self._masks = np.frombuffer(raw["mask"], np.uint8).reshape(self.num_envs, -1).copy()
        return spaces.observation(raw, self._planes, batch=self.num_envs)

    def _merge(self, infos: list[dict], ids) -> dict:
        merged: dict = {}
        for env_id, info in zip(ids, infos):
            merged = self._add_info(merged, spaces.info_with_mask(info, self._masks[env_id], len(self.approaches)), env_id)
        return merged
