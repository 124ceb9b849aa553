"""Experiments: the paper's design and everything around it, in six packages by role.

Each package may import only those listed before it (``tests/test_layers.py`` holds them to
that order, as it holds the top-level packages to theirs):

1. :mod:`.lineup`: agents by name: SODA's conditions, stable-baselines3 algorithms, the
   rl-zoo style hyperparameter files, plugins; the env each is trained on.
2. :mod:`.design`: an experiment's config (the paper's values as defaults, presets,
   overrides) and the one place its values are checked.
3. :mod:`.records`: what an experiment leaves: the results store, a run and its batches,
   published directories, opening either, the accounting of every run, ``check``.
4. :mod:`.analysis`: reading records: the report and its figures, statistics, ``compare``,
   the paper's numbers.
5. :mod:`.running`: making records: GNG training, backends, the driver, ``reproduce``,
   single runs.
6. :mod:`.tracks`: experiments beyond the paper's built from the above: the maze ladder and
   the generalisation track.
"""
