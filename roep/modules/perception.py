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

from roep.choices import CLASSIFIER_FUSIONS, COUNTING_FUSIONS, FUSIONS, check_weights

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
    """Dropout, conv 3x3 128->256, ELU, dropout, conv 3x3 256->256, ELU, global average pool.

    fusion="concat" is the paper's: the query joins only in the memory cell. fusion="film" (ours, a
    model option) also scales and shifts the second conv's channels by the query word before the ELU
    and the pooling (FiLM), so that the pooled vector can say whether the queried object is in view.
    """

    out_dim = VISUAL_DIM

    def __init__(self, dropout: float = 0.18, fusion: str = "concat", word_dim: int = 10):
        super().__init__()
        if fusion not in ("concat", "film"):
            raise ValueError(f"PerceptionHead has no fusion {fusion!r}; valid: concat, film")
        self.fusion = fusion
        self.conv1 = nn.Sequential(nn.Dropout(dropout), nn.Conv2d(FEATURE_CHANNELS, VISUAL_DIM, 3, padding=1), nn.ELU())
        self.conv2 = nn.Sequential(nn.Dropout(dropout), nn.Conv2d(VISUAL_DIM, VISUAL_DIM, 3, padding=1))
        if fusion == "film":
            self.film = nn.Linear(word_dim, 2 * VISUAL_DIM)
            nn.init.zeros_(self.film.weight)  # starts as the identity modulation
            nn.init.zeros_(self.film.bias)

    def forward(self, features: torch.Tensor, word: torch.Tensor | None = None) -> torch.Tensor:
        x = self.conv2(self.conv1(features))
        if self.fusion == "film":
            gamma, beta = self.film(word).unsqueeze(-1).unsqueeze(-1).chunk(2, dim=1)
            x = (1 + gamma) * x + beta
        return F.elu(x).mean(dim=(-2, -1))


class DetectorHead(nn.Module):
    """fusion="detect" (ours, a model option): the query word picks `queried` linear detectors that
    score every cell of the backbone's feature grid, plus `generic` query-independent 1x1 maps (what
    else is in view, e.g. a large object something could hide behind); each map is max-pooled.

    Max pooling keeps an object of a few pixels as strong as a large one (the paper's average pool
    dilutes it 1:256), and a linear read-out of the features learns from far fewer episodes than
    the paper's two 3x3 convolutions (BENCHMARKS.md), at a tenth of their cost.

    fusion="detect_where" (where=True) adds where each map peaks: its soft-argmax, an (x, y) in
    [-1, 1] across the view. Pooling alone says what is in view but not where, and which way to
    circle the table depends on where the occluder stands (BENCHMARKS.md, "Which side to look from").

    fusion="detect_named" (named=the backbone's pretraining classifier) adds one more map, with its
    peak and where: the frozen classifier's log-probability that each cell shows the queried object.
    The classifier learnt from every pixel's segmentation label; the query detectors learn only from
    the existence answer, and confuse small objects with one another (BENCHMARKS.md, session 16).

    fusion="detect_inventory" (inventory=True) adds, beside detect_named's maps, what the view shows by
    name: for each catalogue object the classifier's highest probability in any cell. Max-pooled maps
    say that something is in view, not how many things: with two objects in view nothing can hide
    behind either (a scene holds two at most), with one large one the queried object may (BENCHMARKS.md,
    session 19).

    fusion="detect_count" (count=True) adds, after the inventory, one number: how many objects other
    than the queried one it names (the sum of their entries). With two others named, the queried
    object is not on the table; one weight can learn that for every pair, where the inventory's
    entries each need their own (BENCHMARKS.md, session 25). fusion="detect_tally" computes the same
    vector; the agent routes its last number to the predictor alone (roep.modules.agent.MemoryCell).
    """

    def __init__(self, dropout: float = 0.18, word_dim: int = 10, queried: int = 16, generic: int = 48,
                 where: bool = False, named: dict | None = None, inventory: bool = False, count: bool = False):
        super().__init__()
        if inventory and named is None:
            raise ValueError("the inventory reads the pretraining classifier: pass named")
        if count and not inventory:
            raise ValueError("the count sums the inventory: pass inventory=True")
        self.queried, self.where, self.named, self.inventory = queried, where, named is not None, inventory
        self.count = count
        self.out_dim = (queried + generic + self.named) * (3 if where else 1)
        if inventory:
            self.out_dim += named["bias"].numel() - 1 + count  # one per catalogue object (class 0: none)
        self.dropout = nn.Dropout(dropout)
        self.detectors = nn.Linear(word_dim, queried * (FEATURE_CHANNELS + 1))  # weights and bias per map
        self.generic = nn.Conv2d(FEATURE_CHANNELS, generic, 1)
        if self.named:  # buffers: saved with the model, never trained
            self.register_buffer("named_weight", named["weight"].detach().flatten(1).clone())  # classes x channels
            self.register_buffer("named_bias", named["bias"].detach().clone())

    def forward(self, features: torch.Tensor, word: torch.Tensor, query: torch.Tensor | None = None) -> torch.Tensor:
        x = self.dropout(features)
        detectors = self.detectors(word).view(*word.shape[:-1], self.queried, FEATURE_CHANNELS + 1)
        scores = torch.einsum("...kc,...chw->...khw", detectors[..., :-1], x) + detectors[..., -1:, None]
        maps = [scores, F.elu(self.generic(x))]
        if self.named:
            logp = self.named_logp(features)
            maps.append(self.named_map(logp, query))
        maps = torch.cat(maps, dim=-3).flatten(-2)
        pooled = maps.amax(-1)
        if self.where:
            h, w = x.shape[-2:]
            weights = maps.softmax(-1)
            ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=x.device),
                                    torch.linspace(-1, 1, w, device=x.device), indexing="ij")
            pooled = torch.cat([pooled, weights @ xs.flatten().to(weights.dtype),
                                weights @ ys.flatten().to(weights.dtype)], dim=-1)
        if self.inventory:
            inventory = self.named_inventory(logp)
            pooled = torch.cat([pooled, inventory], dim=-1)
            if self.count:
                queried = inventory.gather(-1, query.long().unsqueeze(-1))
                pooled = torch.cat([pooled, inventory.sum(-1, keepdim=True) - queried], dim=-1)
        return pooled

    def named_logp(self, features: torch.Tensor) -> torch.Tensor:
        """[..., classes, h, w]: the frozen classifier's log-probabilities per cell (class 0: none)."""
        logits = torch.einsum("nc,...chw->...nhw", self.named_weight, features) + self.named_bias[:, None, None]
        return logits.log_softmax(-3).clamp(min=-NAMED_FLOOR)

    @staticmethod
    def named_inventory(logp: torch.Tensor) -> torch.Tensor:
        """[..., objects]: each catalogue object's highest probability in any cell (fusion=detect_inventory)."""
        return logp[..., 1:, :, :].flatten(-2).amax(-1).exp()

    @staticmethod
    def named_map(logp: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """[..., 1, h, w]: log p(the queried object | cell) by the frozen classifier."""
        if query is None:
            raise ValueError("the classifier's heads (fusion=detect_named, detect_inventory, detect_count, detect_tally) read the "
                             "query word's index: pass query")
        index = (query.long() + 1).reshape(*query.shape, 1, 1, 1).expand(*query.shape, 1, *logp.shape[-2:])
        return logp.gather(-3, index)


NAMED_FLOOR = 20.0  # log-probabilities below -20 read as -20: the map's scale stays that of a feature


def head_inputs(fusion: str) -> list[str]:
    """The keys the head for `fusion` reads, in order (the word unless concat, the query's index where the
    head reads the pretraining classifier)."""
    if fusion in CLASSIFIER_FUSIONS:
        return ["features", "word", "query"]
    return ["features"] if fusion == "concat" else ["features", "word"]


def perception_head(fusion: str = "concat", dropout: float = 0.18, word_dim: int = 10,
                    classifier: dict | None = None) -> nn.Module:
    """The trainable head for `fusion` (one of FUSIONS); its `out_dim` is the visual vector's size.
    detect_named, detect_inventory, detect_count and detect_tally need `classifier`, the backbone file's pretraining classifier
    (Backbone.pretrained_classifier)."""
    if fusion not in FUSIONS:
        raise ValueError(f"unknown fusion {fusion!r}; valid: {', '.join(FUSIONS)}")
    if fusion in CLASSIFIER_FUSIONS:
        if classifier is None:
            raise ValueError(f"perception.fusion={fusion} needs a backbone file that keeps its pretraining "
                             "classifier (python -m roep.pretrain saves it; --classifier-for adds one to an older file)")
        return DetectorHead(dropout, word_dim, where=True, named=classifier,
                            inventory=fusion == "detect_inventory" or fusion in COUNTING_FUSIONS,
                            count=fusion in COUNTING_FUSIONS)
    if fusion in ("detect", "detect_where"):
        return DetectorHead(dropout, word_dim, where=fusion == "detect_where")
    return PerceptionHead(dropout, fusion, word_dim)
