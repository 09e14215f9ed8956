"""Inverse reinforcement learning: AIRL (``airl``) and MSRD with BCD (``msrd``)."""

from flair_lib.irl.airl import AIRL, AIRLConfig, AIRLDiscriminator, FusionBuffer, StateReward

__all__ = ["AIRL", "AIRLConfig", "AIRLDiscriminator", "FusionBuffer", "StateReward"]
