"""Visual perception: a frozen torchvision ResNet18 up to layer2, then the paper's trainable head.

Backbone weights (`perception.weights`):
  imagenet  torchvision's ResNet18_Weights.IMAGENET1K_V1, from the torch hub cache or downloaded;
            fails with a clear message when neither works.
  auto      imagenet when it can be had, otherwise a fixed-seed random backbone, with a warning.
  random    the fixed-seed random backbone.
  PATH      a state-dict file (the full ResNet18's keys, or only those up to layer2).
Whatever was used is reported by `Backbone.weights_used`, for the run's metadata.
"""
from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from roep.choices import FUSIONS, check_weights

log = logging.getLogger(__name__)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
RANDOM_SEED = 0  # the random backbone is the same in every run
FEATURE_CHANNELS = 128  # layer2 output
VISUAL_DIM = 256


class WeightsUnavailable(RuntimeError):
    pass


def _imagenet_state_dict() -> dict:
    from torchvision.models import ResNet18_Weights

    weights = ResNet18_Weights.IMAGENET1K_V1
    try:
        return weights.get_state_dict(progress=False, check_hash=True)
    except Exception as exc:  # no cache and no network: URLError, socket timeouts, hash errors
        cache = Path(torch.hub.get_dir()) / "checkpoints" / Path(weights.url).name
        raise WeightsUnavailable(
            f"ImageNet weights for ResNet18 are neither cached at {cache} nor downloadable from "
            f"{weights.url} ({type(exc).__name__}: {exc}); copy the file there, or use "
            "perception.weights=random or a PATH"
        ) from None


def describe_file(path) -> str:
    """A weights file as results should name it: relative to the project when inside it, plus the
    start of its sha256 (the content, whatever the path)."""
    import hashlib
    from pathlib import Path

    path = Path(path).resolve()
    root = Path(__file__).resolve().parents[2]
    name = str(path.relative_to(root)) if path.is_relative_to(root) else str(path)
    return f"{name} (sha256 {hashlib.sha256(path.read_bytes()).hexdigest()[:12]})"


BACKBONE_PARTS = ("conv1", "bn1", "layer1", "layer2")  # the ResNet18 modules a backbone file must hold


def load_backbone_file(net: nn.Module, path) -> dict:
    """Load a backbone file (its "backbone" part, or the whole file: ResNet18 keys, at least up to
    layer2) into the ResNet18 `net`; returns the file's contents."""
    saved = torch.load(path, map_location="cpu", weights_only=True)
    missing, unexpected = net.load_state_dict(saved.get("backbone", saved), strict=False)
    needed = [k for k in missing if k.split(".")[0] in BACKBONE_PARTS]
    if needed or unexpected:
        raise ValueError(f"backbone weights {path}: missing {needed[:3]}, unexpected {unexpected[:3]}")
    return saved


class Backbone(nn.Module):
    """ResNet18 stem + layer1 + layer2, frozen and always in eval mode: pixels -> 128 x h/8 x s/8 (s the
    input size, h = s for square frames, s x its aspect for table frames)."""

    def __init__(self, weights: str = "auto", input_size: int = 224, autocast: bool = False):
        super().__init__()
        from torchvision.models import resnet18

        check_weights(weights)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(RANDOM_SEED)
            net = resnet18(weights=None)
        self.weights_used, self.pretrained_classifier = self._load(net, weights)
        self.input_size = int(input_size)
        # perception.autocast: the frozen convolutions in float16 on a GPU (bfloat16 on the CPU);
        # the features come out in float32 either way
        self.autocast = bool(autocast)
        self.body = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.requires_grad_(False)
        self.eval()
        # channels-last convolutions take about 0.7 of the time here (BENCHMARKS.md), same features to 1e-4
        self.to(memory_format=torch.channels_last)
        self.memo: FeatureMemo | None = None  # set while models are evaluated together (roep.evaluation)

    @staticmethod
    def _load(net: nn.Module, weights: str) -> tuple[str, dict | None]:
        """What was loaded, and the pretraining's per-cell classifier where the file keeps one."""
        if weights == "random":
            return "random", None
        if weights in ("imagenet", "auto"):
            try:
                net.load_state_dict(_imagenet_state_dict())
                return "imagenet", None
            except WeightsUnavailable as exc:
                if weights == "imagenet":
                    raise
                log.warning("%s. perception.weights=auto: using a fixed-seed RANDOM backbone instead", exc)
                return "random", None
        saved = load_backbone_file(net, weights)
        return f"file:{describe_file(weights)}", saved.get("classifier")

    def train(self, mode: bool = True):
        return super().train(False)  # frozen: batch-norm statistics never change

    def fingerprint(self) -> str:
        """Digest of the weights and input size: backbones that compute the same features share it."""
        digest = hashlib.blake2b(f"{self.input_size} {self.autocast}".encode(), digest_size=16)
        for name, tensor in self.state_dict().items():
            digest.update(name.encode())
            digest.update(tensor.contiguous().cpu().numpy().tobytes())
        return digest.hexdigest()

    @torch.no_grad()
    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        if self.memo is not None:
            return self.memo.features(self, pixels)
        return self.features(pixels)

    def input_shape(self, height: int, width: int) -> tuple[int, int]:
        """(height, width) that frames of this shape are resized to: input_size is the width, and a
        table frame (profile.framing) keeps its aspect."""
        return (self.input_size if height == width else round(height * self.input_size / width), self.input_size)

    @torch.no_grad()
    def features(self, pixels: torch.Tensor) -> torch.Tensor:
        x = pixels.to(torch.float32).contiguous(memory_format=torch.channels_last) / 255.0
        height, width = x.shape[-2:]
        size = self.input_shape(height, width)
        if (height, width) != size:
            x = F.interpolate(x, size=size, mode="bilinear", antialias=True, align_corners=False)
        x = (x - self.mean) / self.std
        if not self.autocast:
            return self.body(x)
        half = torch.float16 if x.device.type == "cuda" else torch.bfloat16
        with torch.autocast(x.device.type, dtype=half):
            return self.body(x).to(torch.float32)


class FeatureMemo:
    """Backbone features by frame content, for models evaluated together on the same episodes: a
    frame that one model's backbone has seen is not run again through an identical backbone."""

    def __init__(self):
        self._features: dict[tuple[str, bytes], torch.Tensor] = {}
        self._fingerprints: dict[int, str] = {}
        self.computed = self.reused = 0

    def attach(self, backbone: Backbone) -> None:
        self._fingerprints[id(backbone)] = backbone.fingerprint()
        backbone.memo = self

    def features(self, backbone: Backbone, pixels: torch.Tensor) -> torch.Tensor:
        owner = self._fingerprints[id(backbone)]
        keys = [(owner, hashlib.blake2b(frame.numpy().tobytes(), digest_size=16).digest()) for frame in pixels.cpu()]
        missing = [i for i, key in enumerate(keys) if key not in self._features]
        if missing:
            for i, value in zip(missing, backbone.features(pixels[missing])):
                self._features[keys[i]] = value
        self.computed += len(missing)
        self.reused += len(keys) - len(missing)
        return torch.stack([self._features[key] for key in keys])

    def clear(self) -> None:
        self._features.clear()


class PerceptionHead(nn.Module):
    """fusion="concat", the paper's: dropout, conv 3x3 128->256, ELU, dropout, conv 3x3 256->256, ELU,
    global average pool; the query joins only in the memory cell."""

    out_dim = VISUAL_DIM

    def __init__(self, dropout: float = 0.18):
        super().__init__()
        self.conv1 = nn.Sequential(nn.Dropout(dropout), nn.Conv2d(FEATURE_CHANNELS, VISUAL_DIM, 3, padding=1), nn.ELU())
        self.conv2 = nn.Sequential(nn.Dropout(dropout), nn.Conv2d(VISUAL_DIM, VISUAL_DIM, 3, padding=1))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return F.elu(self.conv2(self.conv1(features))).mean(dim=(-2, -1))


class DetectorHead(nn.Module):
    """Ours (fusion="detect_inventory" and "detect_tally"): the query word picks `queried` linear
    detectors that score every cell of the backbone's feature grid, plus `generic` query-independent
    1x1 maps (what else is in view, e.g. a large object something could hide behind), plus one map of
    the backbone file's frozen pretraining classifier: its log-probability that each cell shows the
    queried object. Each map is max-pooled and gives where it peaks (a soft-argmax, an (x, y) in
    [-1, 1] across the view); then, for each catalogue object, the classifier's highest probability in
    any cell (the inventory: what the view shows by name).

    Why each part (BENCHMARKS.md, "Perception"): max pooling keeps an object of a few pixels as strong
    as a large one (the paper's average pool dilutes it 1:256), and a linear read-out learns from far
    fewer episodes than two 3x3 convolutions; which way to circle depends on where the occluder
    stands; the classifier learnt from every pixel's label, where the detectors learn only from the
    existence answer; max-pooled maps say that something is in view, not how many things, which the
    inventory does.

    count=True (detect_tally) adds one number: how many objects other than the queried one the
    inventory names (the sum of their entries). The agent routes it to the predictor alone
    (roep.modules.agent.MemoryCell): with two others named, the query is not on the table.
    """

    def __init__(self, classifier: dict, dropout: float = 0.18, word_dim: int = 10, queried: int = 16,
                 generic: int = 48, count: bool = False):
        super().__init__()
        self.queried, self.count = queried, count
        self.out_dim = (queried + generic + 1) * 3 + classifier["bias"].numel() - 1 + count  # class 0: none
        self.dropout = nn.Dropout(dropout)
        self.detectors = nn.Linear(word_dim, queried * (FEATURE_CHANNELS + 1))  # weights and bias per map
        self.generic = nn.Conv2d(FEATURE_CHANNELS, generic, 1)
        # buffers: saved with the model, never trained
        self.register_buffer("named_weight", classifier["weight"].detach().flatten(1).clone())  # classes x channels
        self.register_buffer("named_bias", classifier["bias"].detach().clone())

    def forward(self, features: torch.Tensor, word: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        x = self.dropout(features)
        detectors = self.detectors(word).view(*word.shape[:-1], self.queried, FEATURE_CHANNELS + 1)
        scores = torch.einsum("...kc,...chw->...khw", detectors[..., :-1], x) + detectors[..., -1:, None]
        logp = self.named_logp(features)
        maps = torch.cat([scores, F.elu(self.generic(x)), self.named_map(logp, query)], dim=-3).flatten(-2)
        h, w = x.shape[-2:]
        weights = maps.softmax(-1)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=x.device),
                                torch.linspace(-1, 1, w, device=x.device), indexing="ij")
        inventory = self.named_inventory(logp)
        pooled = [maps.amax(-1), weights @ xs.flatten().to(weights.dtype), weights @ ys.flatten().to(weights.dtype),
                  inventory]
        if self.count:
            pooled.append(inventory.sum(-1, keepdim=True) - inventory.gather(-1, query.long().unsqueeze(-1)))
        return torch.cat(pooled, dim=-1)

    def named_logp(self, features: torch.Tensor) -> torch.Tensor:
        """[..., classes, h, w]: the frozen classifier's log-probabilities per cell (class 0: none)."""
        logits = torch.einsum("nc,...chw->...nhw", self.named_weight, features) + self.named_bias[:, None, None]
        return logits.log_softmax(-3).clamp(min=-NAMED_FLOOR)

    @staticmethod
    def named_inventory(logp: torch.Tensor) -> torch.Tensor:
        """[..., objects]: each catalogue object's highest probability in any cell."""
        return logp[..., 1:, :, :].flatten(-2).amax(-1).exp()

    @staticmethod
    def named_map(logp: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """[..., 1, h, w]: log p(the queried object | cell) by the frozen classifier."""
        index = (query.long() + 1).reshape(*query.shape, 1, 1, 1).expand(*query.shape, 1, *logp.shape[-2:])
        return logp.gather(-3, index)


NAMED_FLOOR = 20.0  # log-probabilities below -20 read as -20: the map's scale stays that of a feature


def head_inputs(fusion: str) -> list[str]:
    """The keys the head for `fusion` reads, in order."""
    return ["features"] if fusion == "concat" else ["features", "word", "query"]


def perception_head(fusion: str = "concat", dropout: float = 0.18, word_dim: int = 10,
                    classifier: dict | None = None) -> nn.Module:
    """The trainable head for `fusion` (one of FUSIONS); its `out_dim` is the visual vector's size. Ours
    need `classifier`, the backbone file's pretraining classifier (Backbone.pretrained_classifier).

    A head of one's own: an nn.Module with `out_dim` whose forward reads head_inputs' keys, added here
    and to roep.choices.FUSIONS."""
    if fusion not in FUSIONS:
        raise ValueError(f"unknown fusion {fusion!r}; valid: {', '.join(FUSIONS)}")
    if fusion == "concat":
        return PerceptionHead(dropout)
    if classifier is None:
        raise ValueError(f"perception.fusion={fusion} needs a backbone file that keeps its pretraining "
                         "classifier (python -m roep.pretrain saves it; --classifier-for adds one to an older file)")
    return DetectorHead(classifier, dropout, word_dim, count=fusion == "detect_tally")
