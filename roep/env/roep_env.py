"""The ROEP task as a batched TorchRL environment.

Each batch element is an independent episode: a scene is sampled, the robot starts at view 0 and
sees one frame per step. Actions are `move` (circle_left, circle_right, stop) and `answer`
(no, yes); the answer is read only when the robot stops. After MAX_MOVES moves stop is the only
allowed move, so the answer is always given after seeing the current view (unlike the authors'
implementation, REFERENCE.md section 7). Reward: 0 until the end, then +1/-1 for a right/wrong
answer plus 1/(T+2), T the number of moves.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from roep.objects import NAMES, word_index
from roep.scenes import KINDS, MOST_OBJECTS, SceneSampler
from roep.scenes.geometry import NUM_VIEWS, frame_shape

from .renderer import TabletopRenderer

MOVES = ("circle_left", "circle_right", "stop")
CIRCLE_LEFT, CIRCLE_RIGHT, STOP = range(3)
VIEW_DELTA = {CIRCLE_LEFT: -1, CIRCLE_RIGHT: +1}  # left = 30 degrees clockwise; views count anticlockwise
ANSWERS = ("no", "yes")
MAX_MOVES = 6
MAX_OBJECTS = max(MOST_OBJECTS.values())  # info's object slots: the most any level holds


def episode_reward(correct: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """+1 / -1 for a right / wrong answer plus the latency reward 1 / (T + 2)."""
    return torch.where(correct, 1.0, -1.0) + 1.0 / (moves.to(torch.float32) + 2.0)


def camera_settings(profile) -> dict:
    """The frames a run's profile asks for, as ROEPEnv / make_renderer keywords: `resolution` and
    `framing` (square where a checkpoint predates the setting)."""
    return {"resolution": int(profile["resolution"]), "framing": str(profile.get("framing", "square"))}


class ROEPEnv(EnvBase):
    """Batched robotic object existence prediction.

    Observations: `pixels` (uint8, 3 x H x W), `query` (word index into roep.objects.NAMES),
    `moves` (moves made so far), `action_mask` (allowed moves). Ground truth for evaluation sits
    under `info` (label, scene kind, current view, object ids and poses, the most objects the level's
    scenes hold, the query's visible pixels, -1 with query_pixels=False, which spares reading the
    segmentation); policies must not read it.
    """

    batch_locked = True

    def __init__(self, level: str = "L4", batch_size: int = 8, resolution: int = 256, seed: int | None = 0,
                 holdout_pairs: Iterable = (), pairs: str = "train", renderer: TabletopRenderer | None = None,
                 device: str | torch.device = "cpu", query_pixels: bool = True, framing: str = "square",
                 appearance: str = "fixed", rehearse: str | None = None, rehearse_share: float = 0.0):
        if not isinstance(batch_size, (int, np.integer)) or isinstance(batch_size, bool) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if renderer is not None and (renderer.resolution, renderer.framing) != (resolution, framing):
            raise ValueError(f"renderer resolution {renderer.resolution}, framing {renderer.framing!r} differ from "
                             f"resolution={resolution}, framing={framing!r}")
        self.sampler = SceneSampler(level, seed=seed, holdout_pairs=holdout_pairs, pairs=pairs, appearance=appearance,
                                    rehearse=rehearse, rehearse_share=rehearse_share)
        self.renderer = renderer or TabletopRenderer(resolution, framing=framing)
        super().__init__(batch_size=torch.Size([int(batch_size)]), device=device)
        self.level, self.resolution, self.framing = level, int(resolution), framing
        self.height, self.width = frame_shape(self.resolution, framing)
        self.measure_query_pixels = bool(query_pixels)  # False: info.query_pixels is -1, frames are faster
        n = int(batch_size)
        self.scenes = [None] * n
        self._frames: list[dict[int, tuple[torch.Tensor, dict]]] = [dict() for _ in range(n)]
        self._pixels = torch.zeros(n, self.height, self.width, 3, dtype=torch.uint8)  # HWC, as rendered
        self._view = torch.zeros(n, dtype=torch.int64)
        self._moves = torch.zeros(n, dtype=torch.int64)
        self._query = torch.zeros(n, dtype=torch.int64)
        self._label = torch.zeros(n, dtype=torch.bool)
        self._kind = torch.zeros(n, dtype=torch.int64)
        self._objects = torch.full((n, MAX_OBJECTS), -1, dtype=torch.int64)
        self._poses = torch.zeros(n, MAX_OBJECTS, 3)
        self._query_pixels = torch.zeros(n, dtype=torch.int64)
        self._most_objects = torch.full((n,), MOST_OBJECTS[level], dtype=torch.int64)
        self._make_specs()

    def _make_specs(self) -> None:
        shape, height, width = self.batch_size, self.height, self.width
        self.observation_spec = Composite(
            pixels=Bounded(0, 255, shape=(*shape, 3, height, width), dtype=torch.uint8),
            query=Categorical(len(NAMES), shape=shape),
            moves=Bounded(0, MAX_MOVES, shape=shape, dtype=torch.int64),
            action_mask=Binary(n=len(MOVES), shape=(*shape, len(MOVES)), dtype=torch.bool),
            info=Composite(
                label=Binary(shape=shape, dtype=torch.bool),
                kind=Categorical(len(KINDS), shape=shape),
                view=Categorical(NUM_VIEWS, shape=shape),
                objects=Bounded(-1, len(NAMES) - 1, shape=(*shape, MAX_OBJECTS), dtype=torch.int64),
                poses=Unbounded(shape=(*shape, MAX_OBJECTS, 3)),
                most_objects=Bounded(1, MAX_OBJECTS, shape=shape, dtype=torch.int64),
                query_pixels=Bounded(-1, height * width, shape=shape, dtype=torch.int64),  # -1: not measured
                shape=shape,
            ),
            shape=shape,
        )
        self.action_spec = Composite(
            move=Categorical(len(MOVES), shape=shape),
            answer=Categorical(len(ANSWERS), shape=shape),
            shape=shape,
        )
        self.reward_spec = Unbounded(shape=(*shape, 1))
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=shape)

    # ---- episode state ----------------------------------------------------------------------
    def _new_episode(self, i: int) -> None:
        """Draw element i's scene (its first frame is rendered with the others', _observe)."""
        scene = self.sampler.sample()
        self.scenes[i] = scene
        self._frames[i].clear()
        self._view[i] = 0
        self._moves[i] = 0
        self._query[i] = word_index(scene.query)
        self._label[i] = scene.label
        self._kind[i] = KINDS.index(scene.kind)
        self._objects[i] = -1
        self._poses[i] = 0.0
        for j, (name, x, y, yaw) in enumerate(scene.objects):
            self._objects[i, j] = word_index(name)
            self._poses[i, j] = torch.tensor([x, y, yaw])

    def _observe(self, elements) -> None:
        """The frames of `elements` at their current views, each (episode, view) rendered once, all of
        a step's in one call to the renderer (a RenderPool renders them in parallel)."""
        todo = [(i, int(self._view[i])) for i in elements if int(self._view[i]) not in self._frames[i]]
        rendered = self.renderer.render_many([(self.scenes[i], view) for i, view in todo],
                                             visible=self.measure_query_pixels) if todo else []
        for (i, view), (rgb, visible) in zip(todo, rendered):
            self._frames[i][view] = (torch.from_numpy(rgb), visible)
        for i in elements:
            pixels, visible = self._frames[i][int(self._view[i])]
            self._pixels[i] = pixels
            self._query_pixels[i] = -1 if visible is None else visible.get(self.scenes[i].query, 0)

    def _observation(self) -> TensorDict:
        mask = torch.ones(*self.batch_size, len(MOVES), dtype=torch.bool)
        mask[self._moves >= MAX_MOVES, :STOP] = False
        return TensorDict(
            pixels=self._pixels.permute(0, 3, 1, 2).contiguous(),  # CHW: one batched copy per step
            query=self._query.clone(),
            moves=self._moves.clone(),
            action_mask=mask,
            info=TensorDict(label=self._label.clone(), kind=self._kind.clone(), view=self._view.clone(),
                            objects=self._objects.clone(), poses=self._poses.clone(),
                            most_objects=self._most_objects.clone(), query_pixels=self._query_pixels.clone(),
                            batch_size=self.batch_size),
            batch_size=self.batch_size,
            device=self.device,
        )

    # ---- EnvBase API ------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        todo = range(self.batch_size[0]) if reset is None else reset.reshape(-1).nonzero().flatten().tolist()
        for i in todo:
            self._new_episode(int(i))
        self._observe([int(i) for i in todo])
        out = self._observation()
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        move = tensordict.get("move").reshape(self.batch_size).clone()
        answer = tensordict.get("answer").reshape(self.batch_size)
        move[self._moves >= MAX_MOVES] = STOP  # the mask allows only stop; enforce it
        stop = move == STOP
        moving = (~stop).nonzero().flatten().tolist()
        for i in moving:
            self._view[i] = (self._view[i] + VIEW_DELTA[int(move[i])]) % NUM_VIEWS
            self._moves[i] += 1
        self._observe(moving)
        correct = (answer == 1) == self._label
        reward = torch.where(stop, episode_reward(correct, self._moves), 0.0).unsqueeze(-1)
        out = self._observation()
        done = stop.unsqueeze(-1)
        out.set("reward", reward)
        out.set("done", done)
        out.set("terminated", done.clone())
        out.set("truncated", torch.zeros_like(done))
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.sampler.reseed(seed)
