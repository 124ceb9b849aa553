"""The project's own errors: what the ``soda-bench`` command prints as one line (and nothing else).

A message names the bad value (or file) and what is allowed or how to recover. Anything else a
command raises is a bug and keeps its traceback, so that numpy's or SQLite's own ValueErrors
from a real defect never hide as one-line "user errors".
"""

from __future__ import annotations

from pathlib import Path

from gymnasium.error import ResetNeeded


class SodaBenchError(Exception):
    """Base of every error that is the user's to fix (input, files, a busy directory)."""


class ConfigError(SodaBenchError, ValueError, TypeError):
    """A bad argument, option, layout or config value.

    A ValueError and a TypeError both, so that code catching what Python itself raises for a
    bad value (ValueError) or a value of the wrong type (TypeError) catches it too.
    """


class StoreError(SodaBenchError):
    """A results store, cache or artifact that is damaged, of another version, in use or that
    cannot be written; the message names the file and how to recover."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[Path, str]]:  # crosses processes (Ray) whole
        return (type(self), (self.path, self.problem))


class RunFailed(SodaBenchError):
    """A run of an experiment raised: the message names the run and the cause, and where the
    traceback was written; the same command resumes."""


class Interrupted(SodaBenchError):
    """Ctrl-C (SIGINT) or SIGTERM stopped an experiment; what was committed is kept."""


class EpisodeOver(SodaBenchError, ResetNeeded):
    """A step after the episode ended (terminated or truncated) without a reset: a learner's
    bookkeeping bug that Gymnasium leaves undefined. Refused by every env a learner is handed,
    so that no step is counted in an episode that is over."""


class BudgetSpent(SodaBenchError):
    """A learner stepped on after its run's primitive-step budget was spent and its callback
    had told it to stop: the step is refused and the run is marked (``docs/plugins.md``)."""
