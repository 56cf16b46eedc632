"""Disturbance observers: estimate d in M q̈ + C q̇ + G = τ + d (docs/design.md §3)."""

from absmc.observers.base import DisturbanceObserver
from absmc.observers.momentum import MomentumObserver
from absmc.observers.ndo import NonlinearDisturbanceObserver, ObserverConditionWarning

__all__ = ["DisturbanceObserver", "MomentumObserver", "NonlinearDisturbanceObserver",
           "ObserverConditionWarning"]
