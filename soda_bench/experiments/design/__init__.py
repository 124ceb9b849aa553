"""An experiment's design: :class:`~.config.ExperimentConfig` with the paper's values as
defaults, the presets, command-line overrides, and the one place every value is checked.
May import :mod:`..lineup` (an agent's name and hyperparameters are checked there)."""
