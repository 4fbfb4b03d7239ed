"""The Robot-Following simulator (simulated data, labelled so).

config (SimulatorConfig, follower styles) < warehouse (procedural scenes) < dynamics (robot,
follower and agents integrated) < rater (the hidden rater model) < simulator
(simulate_bundle). See docs/simulator.md.
"""

from __future__ import annotations

from .config import BEHAVIOURS, FollowerStyle, SimulatorConfig
from .dynamics import simulate_follower
from .rater import CueWeights, HiddenRater, Latent, ParticipantEffects, PerceptionCues, Rating
from .simulator import (
    SimulatedParticipant,
    participants_from_bundle,
    sample_behaviours,
    simulate_bundle,
)
from .warehouse import generate_warehouse

__all__ = [
    "BEHAVIOURS",
    "SimulatorConfig",
    "FollowerStyle",
    "CueWeights",
    "HiddenRater",
    "ParticipantEffects",
    "PerceptionCues",
    "Latent",
    "Rating",
    "SimulatedParticipant",
    "simulate_bundle",
    "simulate_follower",
    "generate_warehouse",
    "sample_behaviours",
    "participants_from_bundle",
]
