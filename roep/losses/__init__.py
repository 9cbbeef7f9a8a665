from .roep_loss import ROEPLoss

__all__ = ["ROEPLoss"]
