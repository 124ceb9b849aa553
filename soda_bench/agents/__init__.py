"""The SODA agent (spec §5): Equilibrium-GNG features, TF/HC options, SMDP Sarsa(λ).

Agents depend only on an environment's reset/step (:mod:`.interface`), never on MuJoCo.
"""

from .features import FeatureMap
from .gng import PRESETS, EquilibriumGNG, GNGConfig, gng_config, load_gng
from .interface import AgentEnv, GymScanEnv, scan_to_mm
from .options import OptionConfig, OptionResult, OptionRunner
from .sarsa import SarsaConfig, SmdpSarsa
from .soda import CONDITIONS, LEARNERS, EpisodeStats, EpisodeTrace, SodaAgent
from .walk import train_gng

__all__ = [
    "CONDITIONS",
    "LEARNERS",
    "PRESETS",
    "AgentEnv",
    "EpisodeStats",
    "EpisodeTrace",
    "EquilibriumGNG",
    "FeatureMap",
    "GNGConfig",
    "GymScanEnv",
    "OptionConfig",
    "OptionResult",
    "OptionRunner",
    "SarsaConfig",
    "SmdpSarsa",
    "SodaAgent",
    "gng_config",
    "load_gng",
    "scan_to_mm",
    "train_gng",
]
