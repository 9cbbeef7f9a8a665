"""The agent: perception, word embedding, memory, actor, predictor and value baseline."""
from .agent import Agent, MemoryCell
from .perception import Backbone, PerceptionHead, check_weights
from .policies import POLICIES, mover

__all__ = ["Agent", "Backbone", "MemoryCell", "POLICIES", "PerceptionHead", "check_weights", "mover"]
