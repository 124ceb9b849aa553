"""What an experiment leaves behind, and reading it back.

The results store (SQLite, one writer), a run (its spec, its batches, its checkpoint), the
published-results format and ``export``, opening a store or a published directory alike,
the accounting of every run (finished, stopped, failed) and ``check``. May import
:mod:`..lineup` and :mod:`..design`.
"""
