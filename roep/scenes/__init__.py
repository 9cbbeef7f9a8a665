"""Scene generation (plain numpy): levels, occlusion control, holdout pairs."""
from .holdout import CROSS_PAIRS, HOLDOUT_SIZES, check_pairs, draw_holdout
from .sampler import KINDS, LEVEL_NAMES, LEVELS, MOST_OBJECTS, Scene, SceneSampler, check_level, validate_scene

__all__ = ["CROSS_PAIRS", "HOLDOUT_SIZES", "KINDS", "LEVELS", "LEVEL_NAMES", "MOST_OBJECTS", "Scene", "SceneSampler",
           "check_level", "check_pairs", "draw_holdout", "validate_scene"]
