"""A SODA agent's state as bytes: what a run's checkpoint in the store holds, and what
:class:`~soda_bench.agents.model.SODA` saves."""

from __future__ import annotations

import io
import json
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .soda import SodaAgent


def pack_checkpoint(agent: SodaAgent) -> bytes:
    """An agent's state as an npz: Q, ``meta`` (JSON of its RNG and counts) and, for the
    learners with parts of their own (A2, A1A0), their arrays as ``x_NAME`` and their values
    under ``meta["extra"]``. A0 and A1 checkpoints are as they always were."""
    state = agent.state_dict()
    buf = io.BytesIO()
    meta = {k: state[k] for k in ("rng", "episodes_done", "steps_done")}
    if "env" in state:  # what the env carries between episodes (a drifting robot)
        meta["env"] = state["env"]
    arrays = {}
    if "extra" in state:
        meta["extra"] = state["extra"]["meta"]
        arrays = {f"x_{k}": v for k, v in state["extra"]["arrays"].items()}
    np.savez(buf, Q=state["Q"], meta=np.array(json.dumps(meta)), **arrays)
    return buf.getvalue()


def unpack_checkpoint(blob: bytes) -> dict[str, Any]:
    with np.load(io.BytesIO(blob)) as data:
        meta = json.loads(str(data["meta"]))
        state = {"Q": data["Q"], **meta}
        if "extra" in meta:
            arrays = {k[2:]: data[k] for k in data.files if k.startswith("x_")}
            state["extra"] = {"meta": meta["extra"], "arrays": arrays}
        return state
