"""Experiments: GNG training and calibration, single agent runs, figures (owns files)."""
