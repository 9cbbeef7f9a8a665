"""Pretrain the perception backbone on the project's own rendered frames.

    python -m roep.pretrain --frames 16000 --epochs 10 --resolution 160 --framing table --scenes mixed \
        --schedule cosine --out weights/backbone_mixed_table160_long_cls.pt   (the quick profile's, docs/training.md)

ImageNet weights cannot be had on every machine, and a frozen random ResNet18 learns the task very
slowly (REFERENCE.md section 10). The renderer gives free labels instead: its segmentation says
which object covers every pixel. ResNet18 up to layer2 plus a 1x1 classifier is trained to name
the object (or "none") in every cell of the layer2 feature grid, with its features kept quiet in
cells without an object, from random viewpoints, on single objects (`--scenes one`) or also on
same-category pairs and objects behind non-catalogue props (`--scenes mixed`); never on a
cross-category pair, so no holdout pair is ever seen. The best epoch's backbone and its classifier
are saved with their provenance beside them (FILE.json) and used by `perception.weights=FILE`; the
classifier is read by our perception heads (`perception=ours`: fusion detect_tally).

    python -m roep.pretrain --classifier-for BACKBONE.pt --frames 4000 --epochs 4 ... --out FILE.pt

fits only the classifier on a frozen backbone saved without one (the earlier weights files), on frames of
another seed than its pretraining's, and saves the two together.
"""
from __future__ import annotations

import argparse
import copy
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from roep.choices import FRAMINGS
from roep.devices import where_it_runs
from roep.io import atomic_path, atomic_write_text
from roep.modules.perception import (BACKBONE_PARTS, FEATURE_CHANNELS, IMAGENET_MEAN, IMAGENET_STD, RANDOM_SEED,
                                    load_backbone_file)
from roep.objects import CATALOG, CATEGORIES, NAMES
from roep.objects.primitives import box, upright_cylinder
from roep.scenes import SceneSampler
from roep.scenes.appearance import APPEARANCES
from roep.scenes.geometry import NUM_VIEWS, TABLE_RADIUS, camera_pose
from roep.scenes.holdout import CROSS_PAIRS
from roep.scenes.sampler import GAP

STRIDE = 8  # layer2 downsamples by 8
PRETRAIN_SEED = 424242  # far from the training and test seeds
CLASSIFIER_SEED = PRETRAIN_SEED + 100  # --classifier-for: frames the backbone was not trained on


SCENE_MIXES = ("one", "mixed")
SCHEDULES = ("constant", "cosine")
# mixed: a third each of single objects, same-category pairs and an object behind a prop
MIXED_KINDS = ("one", "same_category_pair", "behind_prop")
# Plain occluders that are no catalogue object: (name, parts). Cross-category pairs, from which the
# holdout pairs are drawn, never appear together in pretraining frames; a prop hides objects instead.
PROPS = (
    ("prop_tall_box", (box(0.12, 0.08, 0.27, (0.55, 0.55, 0.58)),)),
    ("prop_wide_box", (box(0.24, 0.10, 0.17, (0.62, 0.42, 0.25)),)),
    ("prop_low_box", (box(0.18, 0.14, 0.09, (0.20, 0.35, 0.55)),)),
    ("prop_column", (upright_cylinder(0.045, 0.26, (0.85, 0.85, 0.82)),)),
    ("prop_drum", (upright_cylinder(0.07, 0.15, (0.25, 0.45, 0.25)),)),
    ("prop_tower", (box(0.09, 0.09, 0.22, (0.70, 0.20, 0.20)), upright_cylinder(0.03, 0.06, (0.9, 0.8, 0.2), bottom=0.22))),
)
PROP_RADIUS = {name: float(np.linalg.norm(np.concatenate([p.points() for p in parts])[:, :2], axis=1).max())
               for name, parts in PROPS}


SCENE_DESCRIPTIONS = {
    "one": "L1 (single objects), random views",
    "mixed": "random views; a third each: L1 single objects, two objects of the same category (no "
             "cross-category pair, so no holdout pair), one object behind a non-catalogue prop",
}


class PretrainScenes:
    """Scenes and views of the pretraining frames: single objects (`one`), or the `mixed` kinds."""

    def __init__(self, scenes: str, seed: int, appearance: str = "fixed"):
        if scenes not in SCENE_MIXES:
            raise ValueError(f"unknown scene mix {scenes!r}; valid: {', '.join(SCENE_MIXES)}")
        self.scenes = scenes
        # One stream per choice, so that `one` draws the very frames it drew before the mix existed.
        # appearance=random: each scene's looks drawn too (their own generator: the same scenes and views)
        self.views, self.single = np.random.default_rng(seed), SceneSampler("L1", seed=seed, appearance=appearance)
        self.kinds, self.rng = np.random.default_rng(seed + 1), np.random.default_rng(seed + 3)
        every_cross_pair = [p for pairs in CROSS_PAIRS.values() for p in pairs]
        # L2's two-visible scenes with every cross-category pair held out: same-category pairs only
        self.pairs = SceneSampler("L2", seed=seed + 2, holdout_pairs=every_cross_pair, appearance=appearance)

    def draw(self):
        """(kind, scene, view, prop) where prop is None or (name, x, y, yaw) in the table frame."""
        view = int(self.views.integers(NUM_VIEWS))
        kind = "one" if self.scenes == "one" else MIXED_KINDS[int(self.kinds.integers(len(MIXED_KINDS)))]
        if kind == "same_category_pair":
            return kind, self.pairs.sample(), view, None
        scene = self.single.sample()
        if kind == "one":
            return kind, scene, view, None
        for _ in range(50):
            prop = self._prop_in_front(scene.objects[0], view)
            if prop is not None:
                return kind, scene, view, prop
        return "one", scene, view, None

    def _prop_in_front(self, obj, view: int):
        """A prop between the camera of `view` and `obj`, shifted sideways so that it hides some of it."""
        name = PROPS[int(self.rng.integers(len(PROPS)))][0]
        r_prop, r_obj = PROP_RADIUS[name], CATALOG[obj[0]].footprint_radius
        at = np.array(obj[1:3])
        ray = camera_pose(view)[0][:2] - at
        ray /= np.linalg.norm(ray)
        side = np.array([-ray[1], ray[0]])
        xy = at + self.rng.uniform(r_obj + r_prop + GAP, r_obj + r_prop + 0.15) * ray \
            + self.rng.uniform(-1.2, 1.2) * r_prop * side
        if np.hypot(*xy) > TABLE_RADIUS - r_prop or np.hypot(*(xy - at)) <= r_obj + r_prop + GAP:
            return None
        return name, float(xy[0]), float(xy[1]), float(self.rng.uniform(-np.pi, np.pi))


def render_frames(n: int, resolution: int, seed: int, scenes: str = "one", progress: bool = True,
                  framing: str = "square", appearance: str = "fixed"):
    """n frames from random views with per-cell object labels (0 = none), and each frame's kind."""
    from roep.env import TabletopRenderer

    renderer = TabletopRenderer(resolution, framing=framing)
    for name, parts in PROPS:
        renderer.add_prop(name, parts)
    draws = PretrainScenes(scenes, seed, appearance)
    ids = {renderer.actor_id(name): i + 1 for i, name in enumerate(NAMES)}
    lookup = np.zeros(max(ids) + 1, dtype=np.int64)  # props and the table: no label
    for actor, label in ids.items():
        lookup[actor] = label
    height, width = renderer.height, renderer.width
    rows, cols = -(-height // STRIDE), -(-width // STRIDE)  # layer2's grid: ceil(size / 8)
    frames = torch.empty(n, 3, height, width, dtype=torch.uint8)
    labels = torch.empty(n, rows, cols, dtype=torch.int64)
    kinds = []
    placed_prop = None
    for i in tqdm(range(n), desc=f"render ({scenes})", disable=not progress):
        kind, scene, view, prop = draws.draw()
        if placed_prop is not None:
            renderer.place_prop(placed_prop, None)
        if prop is not None:
            renderer.place_prop(prop[0], prop[1:])
        placed_prop = None if prop is None else prop[0]
        rgb, _ = renderer.render(scene, view, visible=False)
        seg = renderer.segmentation()
        obj = np.zeros((rows * STRIDE, cols * STRIDE), dtype=np.int64)
        obj[:height, :width] = lookup[np.clip(seg, 0, len(lookup) - 1)] * (seg < len(lookup))
        frames[i] = torch.from_numpy(rgb).permute(2, 0, 1)
        # A cell belongs to the object that covers any of its pixels: small objects must count.
        labels[i] = torch.from_numpy(obj.reshape(rows, STRIDE, cols, STRIDE).max(axis=(1, 3)))
        kinds.append(kind)
    return frames, labels, kinds


class SegmentationNet(nn.Module):
    def __init__(self):
        super().__init__()
        from torchvision.models import resnet18

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(RANDOM_SEED)
            self.resnet = resnet18(weights=None)
        self.classifier = nn.Conv2d(FEATURE_CHANNELS, len(NAMES) + 1, 1)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, pixels):
        """Per-cell class logits and the layer2 features they come from."""
        x = (pixels.float() / 255.0 - self.mean) / self.std
        r = self.resnet
        features = r.layer2(r.layer1(r.maxpool(r.relu(r.bn1(r.conv1(x))))))
        return self.classifier(features), features

    def backbone_state(self) -> dict:
        return {k: v for k, v in self.resnet.state_dict().items() if k.split(".")[0] in BACKBONE_PARTS}

    def load_backbone(self, path: Path) -> None:
        """A saved backbone (the file's "backbone" part), frozen: only the classifier learns."""
        load_backbone_file(self.resnet, path)
        self.resnet.requires_grad_(False)

    def train(self, mode: bool = True):
        super().train(mode)
        if not next(self.resnet.parameters()).requires_grad:
            self.resnet.eval()  # a frozen backbone keeps its batch-norm statistics
        return self


CATEGORY_OF_LABEL = torch.tensor([-1] + [CATEGORIES.index(CATALOG[n].category) for n in NAMES])


def evaluate(net, frames, labels, kinds, batch: int = 64) -> dict:
    """Cell accuracy, feature activity, and per frame: the single object named right (`one` frames),
    each present object named in some cell (recall, by category) and objects named that are absent."""
    net.eval()
    hits = total = obj_hits = obj_total = single_hits = singles = phantoms = 0
    bg_activity = obj_activity = 0.0
    found, present = torch.zeros(len(CATEGORIES)), torch.zeros(len(CATEGORIES))
    with torch.no_grad():
        for i in range(0, len(frames), batch):
            logits, features = net(frames[i:i + batch])
            pred, y = logits.argmax(1), labels[i:i + batch]
            hits += (pred == y).sum().item()
            total += y.numel()
            on = y > 0
            obj_hits += (pred[on] == y[on]).sum().item()
            obj_total += on.sum().item()
            activity = features.mean(1)
            bg_activity += activity[~on].sum().item()
            obj_activity += activity[on].sum().item()
            classes = len(NAMES) + 1
            is_there = F.one_hot(y.flatten(1), classes).amax(1).bool()[:, 1:]  # frame x object
            is_named = F.one_hot(pred.flatten(1), classes).amax(1).bool()[:, 1:]
            category = CATEGORY_OF_LABEL[1:].expand_as(is_there)
            for c in range(len(CATEGORIES)):
                present[c] += (is_there & (category == c)).sum()
                found[c] += (is_there & is_named & (category == c)).sum()
            phantoms += (is_named & ~is_there).any(1).sum().item()
            single = torch.tensor([k == "one" for k in kinds[i:i + batch]])
            # a single object's frame: the object with the highest cell score names it
            scores = logits[:, 1:].flatten(2).amax(-1)
            single_hits += ((scores.argmax(1) + 1 == y.flatten(1).amax(1)) & single).sum().item()
            singles += single.sum().item()
    return {"cell_accuracy": hits / total, "object_cell_accuracy": obj_hits / max(obj_total, 1),
            "frame_object_accuracy": single_hits / max(singles, 1),
            "object_recall": (found.sum() / present.sum().clamp(min=1)).item(),
            "object_recall_by_category": {c: (found[j] / present[j].clamp(min=1)).item() for j, c in enumerate(CATEGORIES)},
            "phantom_frames": phantoms / len(frames),
            "background_activity": bg_activity / max(total - obj_total, 1), "object_activity": obj_activity / max(obj_total, 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--val-frames", type=int, default=500)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--schedule", default="constant",
                        help="the learning rate over the epochs: constant | cosine (decays to 0 at the last step)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--object-weight", type=float, default=10.0, help="loss weight of object cells vs none")
    parser.add_argument("--background-weight", type=float, default=1.0,
                        help="weight of the penalty on feature activity in cells without an object")
    parser.add_argument("--scenes", default="one",
                        help="one: single objects; mixed: also same-category pairs and objects behind props")
    parser.add_argument("--framing", default="square", help="the frames' framing (profile.framing): square | table")
    parser.add_argument("--appearance", default="fixed",
                        help="the frames' looks (env.appearance): fixed | random (each frame's drawn, roep.scenes.appearance)")
    parser.add_argument("--classifier-for", type=Path, default=None,
                        help="a saved backbone: fit only its classifier, the backbone frozen, and save both")
    parser.add_argument("--out", type=Path, default=Path("weights/backbone_seg128.pt"))
    args = parser.parse_args(argv)
    for name in ("frames", "val_frames", "epochs", "batch"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}", file=sys.stderr)
            return 2
    for name, choices in (("scenes", SCENE_MIXES), ("framing", FRAMINGS), ("schedule", SCHEDULES),
                          ("appearance", APPEARANCES)):
        if getattr(args, name) not in choices:
            print(f"error: --{name} {getattr(args, name)!r} is not valid; valid choices: {', '.join(choices)}",
                  file=sys.stderr)
            return 2
    if args.resolution < 16 or args.resolution % STRIDE:
        print(f"error: --resolution must be a multiple of {STRIDE} and >= 16, got {args.resolution}", file=sys.stderr)
        return 2
    if args.classifier_for is not None and not args.classifier_for.is_file():
        print(f"error: --classifier-for {args.classifier_for}: no such file", file=sys.stderr)
        return 2
    start = time.time()
    try:  # the code it starts with (a commit made while it trains is not its)
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = ""
    seed = PRETRAIN_SEED if args.classifier_for is None else CLASSIFIER_SEED
    torch.manual_seed(seed)
    frames, labels, kinds = render_frames(args.frames + args.val_frames, args.resolution, seed, args.scenes,
                                          framing=args.framing, appearance=args.appearance)
    # after the seed: the classifier's initialisation and the batches' order are the seed's, so the
    # provenance (its command, and where it ran, thread count included) names all the weights depend on
    net = SegmentationNet()
    if args.classifier_for is not None:
        net.load_backbone(args.classifier_for)
    train_x, train_y = frames[: args.frames], labels[: args.frames]
    val_x, val_y, val_kinds = frames[args.frames:], labels[args.frames:], kinds[args.frames:]
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=args.lr)
    steps = args.epochs * -(-args.frames // args.batch)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps) if args.schedule == "cosine" else None
    weight = torch.full((len(NAMES) + 1,), args.object_weight)
    weight[0] = 1.0
    history, best = [], None
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(args.frames)
        bar = tqdm(range(0, args.frames, args.batch), desc=f"epoch {epoch + 1}/{args.epochs}")
        for i in bar:
            idx = perm[i:i + args.batch]
            logits, features = net(train_x[idx])
            loss = F.cross_entropy(logits, train_y[idx], weight=weight)
            # Quiet features where there is no object: the paper's head average-pools the whole grid,
            # where a few object cells must stand out from the table and the floor.
            background = (train_y[idx] == 0).unsqueeze(1)
            loss = loss + args.background_weight * (features * background).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            if scheduler is not None:
                scheduler.step()
            bar.set_postfix(loss=f"{loss.item():.3f}")
        history.append({"epoch": epoch + 1, **evaluate(net, val_x, val_y, val_kinds)})
        # Adam at a constant rate can leave a bad last epoch (seen once: phantom objects everywhere);
        # the epoch kept is the best on the validation frames' object cells
        if best is None or history[-1]["object_cell_accuracy"] > best[0]:
            best = (history[-1]["object_cell_accuracy"], epoch + 1, copy.deepcopy(net.backbone_state()),
                    copy.deepcopy(net.classifier.state_dict()))
        print(json.dumps(history[-1]), flush=True)
    with atomic_path(args.out) as tmp:
        torch.save({"backbone": best[2], "classifier": best[3]}, tmp)
    provenance = {
        "command": "python -m roep.pretrain " + " ".join(argv if argv is not None else sys.argv[1:]),
        "git_commit": commit, "seed": seed, "scenes": SCENE_DESCRIPTIONS[args.scenes],
        "classifier_for": None if args.classifier_for is None else str(args.classifier_for),
        "frames": args.frames, "val_frames": args.val_frames, "epochs": args.epochs,
        "resolution": args.resolution, "framing": args.framing, "appearance": args.appearance,
        "lr": args.lr, "schedule": args.schedule, "batch": args.batch, "object_weight": args.object_weight,
        "background_weight": args.background_weight,
        "seconds": round(time.time() - start, 1), "torch": torch.__version__, "machine": platform.machine(),
        **where_it_runs("cpu", 1),  # the CPU and torch's threads: what a rerun must match to repeat it
        "validation": history, "kept_epoch": best[1],
    }
    atomic_write_text(args.out.with_suffix(".json"), json.dumps(provenance, indent=2) + "\n")
    print(f"wrote {args.out} and {args.out.with_suffix('.json')} in {provenance['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
