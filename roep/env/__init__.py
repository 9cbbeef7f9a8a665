"""The SAPIEN renderer and the TorchRL environment of the ROEP task."""
from .renderer import RenderDeviceError, TabletopRenderer
from .roep_env import ANSWERS, MAX_MOVES, MOVES, ROEPEnv, camera_settings, episode_reward

__all__ = ["ANSWERS", "MAX_MOVES", "MOVES", "ROEPEnv", "RenderDeviceError", "TabletopRenderer", "camera_settings",
           "episode_reward"]
