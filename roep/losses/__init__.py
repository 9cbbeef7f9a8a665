"""Losses: REINFORCE with a learned baseline plus the existence-prediction cross-entropy."""
from .roep_loss import ADVANTAGES, ROEPLoss

__all__ = ["ADVANTAGES", "ROEPLoss"]
