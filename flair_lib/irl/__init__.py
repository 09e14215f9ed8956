"""Inverse reinforcement learning: AIRL (``airl``); MSRD and BCD come with the FLAIR issue."""

from .airl import AIRL, AIRLConfig, AIRLDiscriminator, FusionBuffer, StateReward

__all__ = ["AIRL", "AIRLConfig", "AIRLDiscriminator", "FusionBuffer", "StateReward"]
