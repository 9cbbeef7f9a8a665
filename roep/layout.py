"""Where a reproduction's runs and results live, and which runs it has (roep.reproduce, roep.summary)."""
from __future__ import annotations

from pathlib import Path

from roep.choices import profile_acting

BASELINES = ("passive", "random", "exhaustive")
HOLDOUTS, SEEDS = ("21", "42"), (0, 1, 2)  # the holdout sweep's seeds, and our curriculum's (Table III)
STAGE_ROWS = {"Model_L1": "L1", "Model_L2": "L2", "Model_L3": "L3", "Final": "L4"}


class Layout:
    """Where one profile's runs and results live (ROEP_OUTPUTS / ROEP_RESULTS move them, e.g. in tests)."""

    def __init__(self, profile: str, outputs: Path, results: Path, device: str = "auto", workers: str = "1"):
        self.profile, self.outputs, self.results = profile, outputs, results / profile
        self.device, self.workers = device, workers  # where every step runs (roep.devices, roep.env.workers)
        # how the learned policies act in the evaluation: the profile's rule as it is now, since it
        # changes no training (runs trained before the setting are evaluated by it too)
        self.acting = profile_acting(profile)

    @property
    def clock(self) -> Path:
        """The reproduction's wall clock over its invocations (WallClock)."""
        return self.outputs / self.profile / "reproduce_clock.json"

    def run_dir(self, policy: str = "learned", holdout: str = "none", seed: int = 0) -> Path:
        return self.outputs / self.profile / f"{policy}-holdout_{holdout}-seed{seed}"
