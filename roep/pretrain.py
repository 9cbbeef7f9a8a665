"""Pretrain the perception backbone on the project's own rendered frames.

    python -m roep.pretrain --frames 6000 --epochs 4 --resolution 128 --out weights/backbone_seg128.pt

ImageNet weights cannot be had on every machine, and a frozen random ResNet18 learns the task very
slowly (REFERENCE.md section 10). The renderer gives free labels instead: its segmentation says
which object covers every pixel. ResNet18 up to layer2 plus a 1x1 classifier is trained to name
the object (or "none") in every cell of the layer2 feature grid, with its features kept quiet in
cells without an object, on single-object scenes (no object pairs, so no holdout pair is ever
seen) from random viewpoints. The classifier is then dropped; the
backbone is saved with its provenance beside it (FILE.json) and used by `perception.weights=FILE`.
"""
from __future__ import annotations

import argparse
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

from roep.io import atomic_path, atomic_write_text
from roep.modules.perception import FEATURE_CHANNELS, IMAGENET_MEAN, IMAGENET_STD, RANDOM_SEED
from roep.objects import NAMES
from roep.scenes import SceneSampler
from roep.scenes.geometry import NUM_VIEWS

BACKBONE_PARTS = ("conv1", "bn1", "layer1", "layer2")
STRIDE = 8  # layer2 downsamples by 8
PRETRAIN_SEED = 424242  # far from the training and test seeds


def render_frames(n: int, resolution: int, seed: int, progress: bool = True):
    """n frames of single-object scenes from random views, with per-cell object labels (0 = none)."""
    from roep.env import TabletopRenderer

    renderer = TabletopRenderer(resolution)
    sampler = SceneSampler("L1", seed=seed)
    rng = np.random.default_rng(seed)
    ids = {renderer.actor_id(name): i + 1 for i, name in enumerate(NAMES)}
    lookup = np.zeros(max(ids) + 1, dtype=np.int64)
    for actor, label in ids.items():
        lookup[actor] = label
    cells = resolution // STRIDE
    frames = torch.empty(n, 3, resolution, resolution, dtype=torch.uint8)
    labels = torch.empty(n, cells, cells, dtype=torch.int64)
    for i in tqdm(range(n), desc="render", disable=not progress):
        rgb, _ = renderer.render(sampler.sample(), int(rng.integers(NUM_VIEWS)))
        seg = renderer.segmentation()
        obj = lookup[np.clip(seg, 0, len(lookup) - 1)] * (seg < len(lookup))
        frames[i] = torch.from_numpy(rgb).permute(2, 0, 1)
        # A cell belongs to the object that covers any of its pixels: small objects must count.
        labels[i] = torch.from_numpy(obj[: cells * STRIDE, : cells * STRIDE].reshape(cells, STRIDE, cells, STRIDE).max(axis=(1, 3)))
    return frames, labels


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


def evaluate(net, frames, labels, batch: int = 64) -> dict:
    net.eval()
    hits, total, obj_hits, obj_total, frame_hits, bg_activity, obj_activity = 0, 0, 0, 0, 0, 0.0, 0.0
    with torch.no_grad():
        for i in range(0, len(frames), batch):
            logits, features = net(frames[i:i + batch])
            pred, y = logits.argmax(1), labels[i:i + batch]
            hits += (pred == y).sum().item()
            total += y.numel()
            on = y > 0
            obj_hits += (pred[on] == y[on]).sum().item()
            obj_total += on.sum().item()
            # frame level: the object with the highest cell score names the frame's object
            scores = logits[:, 1:].flatten(2).amax(-1)
            frame_hits += (scores.argmax(1) + 1 == y.flatten(1).amax(1)).sum().item()
            activity = features.mean(1)
            bg_activity += activity[~on].sum().item()
            obj_activity += activity[on].sum().item()
    return {"cell_accuracy": hits / total, "object_cell_accuracy": obj_hits / max(obj_total, 1),
            "frame_object_accuracy": frame_hits / len(frames),
            "background_activity": bg_activity / max(total - obj_total, 1), "object_activity": obj_activity / max(obj_total, 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--val-frames", type=int, default=500)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--object-weight", type=float, default=10.0, help="loss weight of object cells vs none")
    parser.add_argument("--background-weight", type=float, default=1.0,
                        help="weight of the penalty on feature activity in cells without an object")
    parser.add_argument("--out", type=Path, default=Path("weights/backbone_seg128.pt"))
    args = parser.parse_args(argv)
    for name in ("frames", "val_frames", "epochs", "batch"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}", file=sys.stderr)
            return 2
    if args.resolution < 16 or args.resolution % STRIDE:
        print(f"error: --resolution must be a multiple of {STRIDE} and >= 16, got {args.resolution}", file=sys.stderr)
        return 2
    start = time.time()
    torch.manual_seed(PRETRAIN_SEED)
    frames, labels = render_frames(args.frames + args.val_frames, args.resolution, PRETRAIN_SEED)
    train_x, train_y = frames[: args.frames], labels[: args.frames]
    val_x, val_y = frames[args.frames:], labels[args.frames:]
    net = SegmentationNet()
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    weight = torch.full((len(NAMES) + 1,), args.object_weight)
    weight[0] = 1.0
    history = []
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
            bar.set_postfix(loss=f"{loss.item():.3f}")
        history.append({"epoch": epoch + 1, **evaluate(net, val_x, val_y)})
        print(json.dumps(history[-1]), flush=True)
    with atomic_path(args.out) as tmp:
        torch.save({"backbone": net.backbone_state()}, tmp)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = ""
    provenance = {
        "command": "python -m roep.pretrain " + " ".join(argv if argv is not None else sys.argv[1:]),
        "git_commit": commit, "seed": PRETRAIN_SEED, "scenes": "L1 (single objects), random views",
        "frames": args.frames, "val_frames": args.val_frames, "epochs": args.epochs, "resolution": args.resolution,
        "lr": args.lr, "batch": args.batch, "object_weight": args.object_weight,
        "background_weight": args.background_weight,
        "seconds": round(time.time() - start, 1), "torch": torch.__version__, "machine": platform.machine(),
        "validation": history,
    }
    atomic_write_text(args.out.with_suffix(".json"), json.dumps(provenance, indent=2) + "\n")
    print(f"wrote {args.out} and {args.out.with_suffix('.json')} in {provenance['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
