"""Speed of each part of training, measured in one run on this machine.

    python -m roep.bench            a table
    python -m roep.bench --json     one JSON object (render_fps, env_fps, backbone_ms, head_ms, train_eps, ...)

render_fps   raw frames per second of TabletopRenderer.render at the profile's resolution (RGB only,
             as training renders; render_segmentation_fps also reads the segmentation)
env_fps      observations per second of ROEPEnv stepping random moves, batched as the profile trains;
             env_over_render = env_fps / render_fps, the two measured in alternating rounds (each
             round's own ratio in env_over_render_by_round)
backbone_ms  frozen backbone, inference, per image (batched as in training), channels-last as the
             code runs it; backbone_ms_contiguous: the same with the default memory format (before);
             backbone_train_ms: the same backbone trained instead of frozen, forward + backward
oracle_ms    the ground-truth oracle acting on one L4 scene from the start view until it stops (what
             the teacher, the imitation targets and the reasoning metrics pay per episode, on the CPU)
head_ms      the profile's trainable perception head (perception.fusion), forward + backward, per
             image; head_ms_by_fusion: every head option, in the same run
train_eps    training episodes per second of the profile's L4 stage, end to end (a fresh agent), on the
             default device (device=auto); train_eps_by_device: the same on every device present
env_fps_by_workers   env_fps with env.workers=1, 2 and each power of two up to the core count;
             train_eps_by_workers: train_eps (default device) with as many renderer processes
first_frame_s  a process's first renderer, built and rendering its first frame (SAPIEN's set-up, paid by
             every command and renderer process); first_frame_with_brdf_table_s: the same while letting
             SAPIEN compute its BRDF lookup table, as the renderer did before (it skips it now)
devices      the name of each device present (the CPU's model and cores, each GPU's name), and
             render_device: the Vulkan device SAPIEN renders with (sapien.render.get_device_summary)
cpu_capability, cpu_kernels  the instruction set of torch's CPU kernels and the variables that pin
             it (roep.CPU_KERNELS: AVX2 unless set otherwise; with them unset torch takes AVX-512 where
             the CPU has it)
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

from roep import cpu_kernels

# torchrl logs to stdout unless told otherwise (read when torchrl is first imported, below): --json's
# stdout is the JSON object alone
os.environ.setdefault("TORCHRL_CONSOLE_STREAM", "stderr")

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn, repeat: int) -> float:
    fn()  # warm-up (shader compilation, allocator)
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def l4_scenes(count: int) -> list:
    from roep.scenes import SceneSampler

    sampler = SceneSampler("L4", seed=1)
    return [sampler.sample() for _ in range(count)]


def bench_render(renderer, scenes: list, visible: bool = False) -> float:
    """Frames per second rendering `scenes`, each from one of the twelve views in turn."""
    renderer.render(scenes[0], 0)
    start = time.perf_counter()
    for i, scene in enumerate(scenes):
        renderer.render(scene, i % 12, visible=visible)
    return len(scenes) / (time.perf_counter() - start)


def bench_first_frame(resolution: int, framing: str, skip_brdf_table: bool) -> float:
    """Seconds to build a renderer and render one frame; SAPIEN computes its BRDF table once per process,
    so measure skip_brdf_table=True first."""
    from roep.env import TabletopRenderer
    from roep.scenes import SceneSampler

    scene = SceneSampler("L4", seed=1).sample()
    start = time.perf_counter()
    TabletopRenderer(resolution, framing=framing, skip_brdf_table=skip_brdf_table).render(scene, 0)
    return time.perf_counter() - start


class RandomMoves:
    """ROEPEnv stepping random moves (stop included), done elements reset: every step delivers `batch`
    observations."""

    def __init__(self, renderer, batch: int):
        from roep.env import ROEPEnv

        self.env = ROEPEnv("L4", batch_size=batch, resolution=renderer.resolution, framing=renderer.framing,
                           seed=2, renderer=renderer, query_pixels=False)  # as in training
        self.batch, self.generator = batch, torch.Generator().manual_seed(0)
        self.td = self.env.reset()

    def seconds(self, steps: int) -> float:
        from tensordict import TensorDict

        start = time.perf_counter()
        for _ in range(steps):
            move = torch.multinomial(self.td["action_mask"].float(), 1, generator=self.generator).squeeze(-1)
            action = TensorDict(move=move, answer=torch.zeros(self.batch, dtype=torch.int64), batch_size=[self.batch])
            _, self.td = self.env.step_and_maybe_reset(self.td.update(action))
        return time.perf_counter() - start


def bench_env(renderer, batch: int, steps: int = 40) -> float:
    """env_fps in one window of `steps` steps (the renderer processes' scale-up)."""
    return steps * batch / RandomMoves(renderer, batch).seconds(steps)


def bench_env_over_render(renderer, batch: int, rounds: int = 6, frames: int = 200, steps: int = 5) -> dict:
    """render_fps and env_fps measured in alternating rounds of about a second each, so that both meet the
    same load on a shared machine (one window each drifted 0.68-1.32 here, entry 35); each fps is the
    rounds' total, env_over_render their ratio, env_over_render_by_round each round's own."""
    scenes, env = l4_scenes(frames), RandomMoves(renderer, batch)
    env.seconds(1)  # warm-up
    render_s, env_s = [], []
    for _ in range(rounds):
        render_s.append(frames / bench_render(renderer, scenes))
        env_s.append(env.seconds(steps))
    render_fps, env_fps = rounds * frames / sum(render_s), rounds * steps * batch / sum(env_s)
    return {"render_fps": render_fps, "env_fps": env_fps, "env_over_render": env_fps / render_fps,
            "env_over_render_by_round": [steps * batch * r / (frames * e) for r, e in zip(render_s, env_s)]}


def bench_oracle(resolution: int, scenes: int = 200) -> float:
    """Milliseconds per L4 scene of the oracle's moves from view 0 until it stops, with empty caches."""
    from roep.env.roep_env import MAX_MOVES, STOP, VIEW_DELTA
    from roep.modules import policies
    from roep.scenes import SceneSampler
    from roep.scenes.geometry import NUM_VIEWS

    sampler = SceneSampler("L4", seed=2)
    drawn = [sampler.sample() for _ in range(scenes)]
    for cached in (policies.silhouette, policies.largest_pixels, policies.visibility):
        cached.cache_clear()
    seen = policies.SEEN.at(resolution)
    start = time.perf_counter()
    for scene in drawn:
        view = 0
        for _ in range(MAX_MOVES):
            move = policies.oracle_move(scene.query, scene.objects, view, seen)
            if move == STOP:
                break
            view = (view + VIEW_DELTA[move]) % NUM_VIEWS
    return 1000 * (time.perf_counter() - start) / scenes


def bench_networks(input_size: int, weights: str, batch: int = 32, frame: tuple[int, int] | None = None) -> dict:
    """Milliseconds per image of the frozen backbone (channels-last, and contiguous as before), of the
    same backbone's forward + backward if it were trained, and of each head option's forward + backward,
    on the backbone's input for frames of `frame` = (height, width) (None: square)."""
    from roep.modules.agent import WORD_DIM
    from roep.modules.perception import FEATURE_CHANNELS, FUSIONS, Backbone, head_inputs, perception_head
    from roep.objects import NAMES

    backbone = Backbone(weights, input_size)
    contiguous = copy.deepcopy(backbone).to(memory_format=torch.contiguous_format)
    shape = backbone.input_shape(*frame) if frame else (input_size, input_size)
    pixels = torch.randint(0, 256, (batch, 3, *shape), dtype=torch.uint8)
    with torch.inference_mode():
        backbone_s = _timed(lambda: backbone(pixels), 5)
        contiguous_s = _timed(lambda: contiguous.body((pixels / 255.0 - contiguous.mean) / contiguous.std), 5)
        features = backbone(pixels)
    trained = copy.deepcopy(backbone).requires_grad_(True)
    scaled = (pixels.to(torch.float32).contiguous(memory_format=torch.channels_last) / 255.0 - trained.mean) / trained.std

    def backbone_step():
        trained.zero_grad()
        trained.body(scaled).mean().backward()

    train_s = _timed(backbone_step, 5)
    given = {"features": features.clone(), "word": torch.randn(batch, WORD_DIM),
             "query": torch.randint(len(NAMES), (batch,))}
    classifier = {"weight": torch.randn(len(NAMES) + 1, FEATURE_CHANNELS, 1, 1), "bias": torch.zeros(len(NAMES) + 1)}
    heads = {}
    for fusion in FUSIONS:
        head = perception_head(fusion, 0.18, WORD_DIM, classifier)
        inputs = [given[key] for key in head_inputs(fusion)]

        def head_step():
            head.zero_grad()
            head(*inputs).sum().backward()

        heads[fusion] = 1000 * _timed(head_step, 5) / batch
    per_image = {"backbone_ms": backbone_s, "backbone_ms_contiguous": contiguous_s, "backbone_train_ms": train_s}
    return {**{k: 1000 * s / batch for k, s in per_image.items()}, "heads": heads}


def bench_training(profile: str, episodes: int, renderer, device: str = "auto") -> float:
    from hydra import compose, initialize_config_dir

    from roep.config import register
    from roep.experiment import Experiment

    register()
    with tempfile.TemporaryDirectory() as tmp, initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", [f"profile={profile}", "~stage@stages.L1", "~stage@stages.L2", "~stage@stages.L3",
                                 f"stages.L4.episodes={episodes}", f"run_dir={tmp}",
                                 "evaluate=false", f"profile.log_every={episodes}", f"profile.checkpoint_every={episodes}",
                                 f"device={device}"])
        experiment = Experiment(cfg)
        experiment._renderer = renderer  # already warm: shader compilation is not training
        result = experiment.run()[0]
    return result["episodes"] / result["wall_clock_seconds"]


def worker_counts(cores: int) -> list[int]:
    """1, 2 and each power of two up to the core count."""
    counts, k = [1, 2], 4
    while k <= cores:
        counts.append(k)
        k *= 2
    return counts


def bench_workers(profile: str, train_episodes: int, camera: dict, batch: int, serial: dict) -> tuple[dict, dict]:
    """env_fps and train_eps for each worker count (1: the serial renderer's, `serial`, measured already)."""
    from roep.devices import usable_cores
    from roep.env.workers import RenderPool

    env_fps, train_eps = {"1": serial["env_fps"]}, {"1": serial["train_eps"]}
    for count in worker_counts(usable_cores())[1:]:
        pool = RenderPool(camera["resolution"], count, framing=camera["framing"])
        try:
            env_fps[str(count)] = bench_env(pool, batch)
            train_eps[str(count)] = bench_training(profile, train_episodes, pool)
        finally:
            pool.close()
    return env_fps, train_eps


def render_device() -> str:
    """The first line of SAPIEN's device summary: the Vulkan device it renders with."""
    import sapien

    return sapien.render.get_device_summary().strip().splitlines()[0]


def run(profile: str = "quick", train_episodes: int = 256) -> dict:
    from hydra import compose, initialize_config_dir

    from roep.config import register

    register()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", [f"profile={profile}"])
    from roep.env import TabletopRenderer, camera_settings

    p = cfg.profile
    camera = camera_settings(p)
    first_frame = {skip: bench_first_frame(p.resolution, camera["framing"], skip) for skip in (True, False)}
    renderer = TabletopRenderer(p.resolution, framing=camera["framing"])
    overhead = bench_env_over_render(renderer, p.parallel_episodes)
    render_segmentation_fps = bench_render(renderer, l4_scenes(100), visible=True)
    env_fps = overhead["env_fps"]
    oracle_ms = bench_oracle(p.resolution)
    weights = cfg.perception.weights if Path(cfg.perception.weights).is_file() else "random"
    networks = bench_networks(cfg.perception.input_size, weights, frame=(renderer.height, renderer.width))
    heads = networks.pop("heads")
    from roep.devices import available_devices, device_name, resolve_device

    default = str(resolve_device("auto"))
    by_device = {device: bench_training(profile, train_episodes, renderer, device) for device in available_devices()}
    train_eps = by_device[default]
    env_by_workers, train_by_workers = bench_workers(profile, train_episodes, camera, p.parallel_episodes,
                                                     {"env_fps": env_fps, "train_eps": train_eps})
    return {"profile": profile, "resolution": int(p.resolution), "framing": camera["framing"],
            "frame": f"{renderer.width}x{renderer.height}", "input_size": int(cfg.perception.input_size),
            "batch": int(p.parallel_episodes), "threads": torch.get_num_threads(),
            "render_fps": round(overhead["render_fps"], 1), "render_segmentation_fps": round(render_segmentation_fps, 1),
            "env_fps": round(env_fps, 1), "env_over_render": round(overhead["env_over_render"], 3),
            "env_over_render_by_round": [round(r, 3) for r in overhead["env_over_render_by_round"]],
            "first_frame_s": round(first_frame[True], 2),
            "first_frame_with_brdf_table_s": round(first_frame[False], 2), "oracle_ms": round(oracle_ms, 2),
            **{k: round(v, 2) for k, v in networks.items()},
            "fusion": cfg.perception.fusion, "head_ms": round(heads[cfg.perception.fusion], 2),
            "head_ms_by_fusion": {k: round(v, 2) for k, v in heads.items()}, "train_eps": round(train_eps, 2),
            "train_episodes": train_episodes, "device": default,
            "env_fps_by_workers": {k: round(v, 1) for k, v in env_by_workers.items()},
            "train_eps_by_workers": {k: round(v, 2) for k, v in train_by_workers.items()},
            "train_eps_by_device": {k: round(v, 2) for k, v in by_device.items()},
            "devices": {d: device_name(d) for d in available_devices()}, "render_device": render_device(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "cpu_kernels": cpu_kernels()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="python -m roep.bench [--json] [--profile quick]")
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--train-episodes", type=int, default=256)
    args = parser.parse_args(argv)
    profiles = sorted(p.stem for p in (ROOT / "conf" / "profile").glob("*.yaml"))
    if args.profile not in profiles:
        print(f"error: --profile {args.profile!r} is not valid; valid choices: {', '.join(profiles)}", file=sys.stderr)
        return 2
    if args.train_episodes < 1:
        print(f"error: --train-episodes {args.train_episodes} is not valid; it must be >= 1", file=sys.stderr)
        return 2
    result = run(args.profile, args.train_episodes)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
