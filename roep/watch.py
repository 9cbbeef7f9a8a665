"""Watch a model think: play one episode and draw, per step, what it saw, how sure it was that the
queried object is on the table, and what it did; at the end its answer and the truth.

    python -m roep.watch weights/roep_quick_seed0.pt --level L3 --seed 4 --query marble
    python -m roep.watch weights/roep_quick_seed0.pt --query marble --scene cracker_box:0.05,0.0 marble:-0.12,0.02
    python -m roep.watch CHECKPOINT ... --out watch.png --gif watch.gif

A scene of your own: `NAME:X,Y[,YAW]` per object (metres in the table frame, the start camera on the
+x axis; yaw in radians), one or two objects; the label is whether the query is among them.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roep.choices import GREEDY_MOVES
from roep.errors import UsageError
from roep.objects import CATALOG, NAMES
from roep.scenes import LEVELS, Scene, SceneSampler, check_level, validate_scene

MAX_DRAWS = 2000  # scenes drawn from a level to find one with the asked query


def parse_object(text: str) -> tuple[str, float, float, float]:
    """`NAME:X,Y[,YAW]` -> (name, x, y, yaw); ValueError naming what is wrong."""
    name, sep, place = text.partition(":")
    if name not in CATALOG:
        raise ValueError(f"unknown object {name!r} in --scene; valid objects: {', '.join(NAMES)}")
    try:
        numbers = [float(v) for v in place.split(",")] if sep else []
    except ValueError:
        numbers = []
    if len(numbers) not in (2, 3):
        raise ValueError(f"--scene {text!r}: give NAME:X,Y or NAME:X,Y,YAW (metres, radians)")
    x, y, yaw = (*numbers, 0.0)[:3]
    return (name, x, y, yaw)


def custom_scene(specs: list[str], query: str) -> Scene:
    """The scene a user placed, checked like a generated one (known names, on the table, apart)."""
    objects = tuple(parse_object(spec) for spec in specs)
    if not 1 <= len(objects) <= 2:
        raise ValueError(f"--scene takes one or two objects, got {len(objects)}")
    if len(objects) == 2 and objects[0][0] == objects[1][0]:
        raise ValueError(f"--scene names {objects[0][0]!r} twice; the table holds distinct objects")
    kind = "one" if len(objects) == 1 else "two_visible"
    scene = Scene(objects, query, query in {o[0] for o in objects}, kind)
    validate_scene(scene)
    if len(objects) == 2:
        from roep.modules.policies import SEEN, Seen, seen_from

        occlusion = Seen(SEEN.share, pixels=0)  # the kind is about occlusion, not about an object's size
        hidden = [o for o in objects if not seen_from(o, [p for p in objects if p is not o], 0, occlusion)]
        scene = Scene(objects, query, scene.label, "two_occluded" if hidden else "two_visible")
    return scene


def drawn_scene(level: str, seed: int, query: str | None) -> Scene:
    """The first scene of `level` drawn from `seed` (with the asked query, if one is asked)."""
    sampler = SceneSampler(level, seed=seed)
    for _ in range(MAX_DRAWS):
        scene = sampler.sample()
        if query is None or scene.query == query:
            return scene
    raise ValueError(f"no {level} scene with query {query!r} in {MAX_DRAWS} draws from seed {seed}")


class FixedScene:
    """A scene source with the sampler's interface that always gives the same scene."""

    def __init__(self, scene: Scene):
        self.scene = scene

    def sample(self) -> Scene:
        return self.scene

    def reseed(self, seed) -> None:
        pass


def play(agent, camera: dict, scene: Scene, keep=()):
    """One greedy episode of `scene`; returns the episode with per-step pixels and answer logits, and
    the other per-step entries named in `keep`."""
    from roep.env import ROEPEnv
    from roep.evaluation import run_episodes

    env = ROEPEnv("L4", batch_size=1, seed=0, query_pixels=False, **camera)
    env.sampler = FixedScene(scene)
    return run_episodes(agent, agent.policy(), env, 1, keep=("pixels", "answer_logits", *keep))


def steps_of(episode) -> list[dict]:
    """Per step: the view, the probability that the object is there, the move taken."""
    import torch

    from roep.env import MOVES

    n = int(episode["steps", "mask"][0].sum())
    present = torch.softmax(episode["steps", "answer_logits"][0, :n].float(), -1)[:, 1]
    return [{"step": t, "view": int(episode["steps", "view"][0, t]), "p_present": float(present[t]),
             "move": MOVES[int(episode["steps", "move"][0, t])],
             "pixels": episode["steps", "pixels"][0, t].permute(1, 2, 0).numpy()} for t in range(n)]


def draw(scene: Scene, steps: list[dict], answer: str, out: Path, source: str) -> Path:
    """A strip: one panel per step with its frame, p(present) and move; the outcome in the title."""
    from roep.show import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(steps), figsize=(2.6 * max(2, len(steps)), 3.4), squeeze=False)
    for ax, step in zip(axes[0], steps):
        ax.imshow(step["pixels"])
        ax.set_axis_off()
        action = step["move"] if step["move"] != "stop" else f"stop: answer {answer}"
        ax.set_title(f"step {step['step']}, view {step['view']}\np(there) = {step['p_present']:.2f}\n{action}",
                     fontsize=8, loc="left")
    truth = "yes" if scene.label else "no"
    verdict = "right" if answer == truth else "wrong"
    fig.suptitle(f'"{scene.query}?"  on the table: {" + ".join(scene.names)}  ({source})\n'
                 f"answer {answer}, truth {truth}: {verdict}, after {len(steps) - 1} moves", fontsize=9)
    return save_figure(fig, out, dpi=100, top=1 - 0.55 / fig.get_figheight())


def gif(scene: Scene, steps: list[dict], answer: str, out: Path) -> Path:
    """The episode as an animated GIF, one frame per step."""
    from roep.show import animate

    truth = "yes" if scene.label else "no"
    panels = [(step["pixels"], f'"{scene.query}?" step {step["step"]}\np(there) {step["p_present"]:.2f}: '
               + (step["move"] if step["move"] != "stop" else f"answer {answer} (truth {truth})")) for step in steps]
    return animate(panels, out, seconds_per_frame=1.0, figsize=(3.2, 3.7))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="python -m roep.watch CHECKPOINT [--level L3 --seed N] "
                                                 "[--query NAME] [--scene NAME:X,Y ...] [--out PNG] [--gif GIF]")
    parser.add_argument("checkpoint", help="a .pt file, a stage directory or a run directory")
    parser.add_argument("--level", default="L3", help=f"one of {', '.join(LEVELS)} (a drawn scene)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (a drawn scene)")
    parser.add_argument("--query", help="the object asked about (needed with --scene)")
    parser.add_argument("--scene", nargs="+", metavar="NAME:X,Y[,YAW]", help="place the objects yourself")
    parser.add_argument("--out", type=Path, default=Path("watch.png"))
    parser.add_argument("--gif", type=Path, help="also write the episode as an animated GIF")
    parser.add_argument("--greedy-moves", help=f"how the move policy acts: {' | '.join(GREEDY_MOVES)} "
                                               "(default: the checkpoint's acting.greedy_moves)")
    parser.add_argument("--stop-when-sure", type=float, help="stop where the predictor is surer of its answer than "
                                                             "this, in [0.5, 1.0] (1.0: never; default: the "
                                                             "checkpoint's acting.stop_when_sure)")
    args = parser.parse_args(argv)
    try:  # every check before the model is loaded or a frame rendered
        if args.greedy_moves is not None and args.greedy_moves not in GREEDY_MOVES:
            raise ValueError(f"--greedy-moves {args.greedy_moves!r} is not valid; valid choices: {', '.join(GREEDY_MOVES)}")
        if args.stop_when_sure is not None and not 0.5 <= args.stop_when_sure <= 1.0:
            raise ValueError(f"--stop-when-sure {args.stop_when_sure!r} is not valid; it must be in [0.5, 1.0] (1.0: never)")
        if args.query is not None and args.query not in CATALOG:
            raise ValueError(f"unknown object {args.query!r} for --query; valid objects: {', '.join(NAMES)}")
        if args.scene:
            if args.query is None:
                raise ValueError("--scene needs --query NAME: the object to ask about")
            scene, source = custom_scene(args.scene, args.query), "your scene"
        else:
            check_level(args.level)
            if args.seed < 0:
                raise ValueError(f"--seed must be >= 0, got {args.seed}")
            scene, source = drawn_scene(args.level, args.seed, args.query), f"{args.level} seed {args.seed}"
        from roep.checkpoint import load_agent, resolve_checkpoint

        agent, state = load_agent(resolve_checkpoint(args.checkpoint), greedy_moves=args.greedy_moves,
                                  stop_when_sure=args.stop_when_sure)
    except (ValueError, UsageError) as exc:  # our checks; a bad or unsafe checkpoint
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from roep.env import ANSWERS, camera_settings

    episode = play(agent, camera_settings(state["config"]["profile"]), scene)
    steps = steps_of(episode)
    answer = ANSWERS[int(episode["answer"][0])]
    for step in steps:
        print(f"step {step['step']}  view {step['view']:2d}  p(there) {step['p_present']:.2f}  {step['move']}")
    print(f'"{scene.query}?" on {" + ".join(scene.names)}: answer {answer}, truth {"yes" if scene.label else "no"}')
    print(f"wrote {draw(scene, steps, answer, args.out, source)}")
    if args.gif:
        print(f"wrote {gif(scene, steps, answer, args.gif)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
