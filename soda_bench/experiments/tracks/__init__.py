"""Experiments beyond the paper's, built from the packages before this one: the maze ladder
(one experiment a maze) and the generalisation track (train on some mazes, score on others)."""
