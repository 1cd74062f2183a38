"""``unload/Unload-v0``: one simulator of the unloading task as a ``gymnasium.Env``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from . import _core, spaces

class UnloadEnv(gym.Env):
    """The robotic unloading task: each action picks at one pixel of the 64 x 64 image.

    Keywords:
      scene: "paper" (the paper's 7 x 6 wall), "mixed", "messy" or "blend".
      reward: "vertical" (R_v = 1 + 2 z_pick per pick), "binary" (R_b = 1) or
        "parcel_centre" (R_c = 1 + 2 z of the picked parcel's centre); None takes
        the simulator's default (vertical).
      observation: the planes to observe: "rgb" (a Box of uint8, the agent's input), or
        several of "rgb", "depth", "points", "mask" (a Dict).
      action: "discrete" (Discrete(4096 x approaches), approach * 4096 + v * 64 + u) or
        "multi-discrete" ((v, u), or (approach, v, u) with several approaches).
      approaches: the approaches an action chooses from, one channel each, in order, of
        "front", "top", "normal"; None takes the simulator's default (["front"]).
      mask_failed: after a failed pick, the mask ("mask" plane, action_masks()) leaves
        out the face it failed on until a pick succeeds (default False).
      reach_check: plan an action's whole path before it is taken, as the actors do:
        reachable(action) answers whether the arm reaches it (default False).
      aim: where on the chosen face the pad goes: "none" (the chosen pixel, the
        paper's), "face_centre" (the centre of the face seen there) or "seal" (the
        nearby pixel where most cups look sealed); an aim other than "none" needs
        reach_check=True and is taken where the arm reaches it, else the chosen pixel
        (info["step"]["action"] says which was taken).
      With reach_check, ``env.unwrapped.reachable(action)`` answers whether the arm
      reaches the whole path of a pick (``gymnasium.make``'s wrappers do not forward it).
      render_mode: None or "rgb_array" (the camera's full 720 x 1280 picture).

    An episode ends (``terminated``) when no parcel is left; every decision removes at
    least one parcel, so it never needs truncating. ``info`` holds the episode so far
    (picks, failures by reason, disturbed, fallen, ...), the step's details under "step"
    and the W_I mask as "action_mask".
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        scene: str = "paper",
        reward: str | None = None,
        observation=("rgb",),
        action: str = "discrete",
        render_mode: str | None = None,
        approaches=None,
        mask_failed: bool = False,
        reach_check: bool = False,
        aim: str = "none",
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}: use None or 'rgb_array'")
        self.render_mode = render_mode
        planes = spaces.check_planes(observation)
        self.simulator = _core.Simulator(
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
        self.approaches = tuple(self.simulator.approaches)
        self._planes, self.observation_space, self.action_space = spaces.spaces_of(
            observation, action, len(self.approaches)
        )
        self._action = action
        self._mask = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts the episode of ``seed`` (the same as ``unload sim --seed``); without a
        seed, the next training seed from the env's generator. A scene that settles with
        nothing to pick is passed over for the next seed drawn from the seed given, as the
        vector env does (info["seed"] says which was played)."""
        if seed is not None:
            seed = spaces.seed_value(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset takes no options, got {options!r}")
        if seed is None:
            seed = _core.training_seed(int(self.np_random.integers(2**63)))
        raw = self.simulator.reset(seed)
        return self._observe(raw), self._info(self.simulator.info())

    def step(self, action):
        index = spaces.action_index(action, self._action, len(self.approaches))
        raw, reward, done, info = self.simulator.step(index)
        return self._observe(raw), float(reward), bool(done), False, self._info(info)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        full = self.simulator.render_full()
        if full is None:
            return None
        rgb, height, width = full
        return np.frombuffer(rgb, np.uint8).reshape(height, width, 3)

    def reachable(self, action) -> bool:
        """Whether the arm reaches the whole pick path of ``action`` (in the env's action
        format) in the current observation; needs ``reach_check=True``."""
        index = spaces.action_index(action, self._action, len(self.approaches))
        return bool(self.simulator.reachable(index))

    def action_masks(self) -> np.ndarray:
        """Which Discrete actions pick inside the workspace W_I: bool, 4096 per approach
        (the same pixels on each), for masked agents. It is per action, not per
        MultiDiscrete component."""
        return spaces.action_mask(self._mask, len(self.approaches))

    def _observe(self, raw: dict):
        self._mask = np.frombuffer(raw["mask"], np.uint8).copy()
        return spaces.observation(raw, self._planes)

    def _info(self, info: dict) -> dict:
        return spaces.info_with_mask(info, self._mask, len(self.approaches))
