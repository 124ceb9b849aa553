"""A SODA agent's state as bytes: what a run's checkpoint in the store holds, and what
:class:`~soda_bench.agents.model.SODA` saves."""

from __future__ import annotations

import io
import json
import zipfile
from typing import TYPE_CHECKING, Any

import numpy as np

# What a checkpoint may unpack to. Checkpoints are written compressed (A2's climbers and
# A1A0's route scans shrink about 3x); a member's declared size bounds what zipfile inflates
# for it, so checking the declared sizes before reading stops a hostile npz (a zip bomb in a
# published directory) from filling memory. The largest published checkpoint unpacks to
# under 2 MB.
MAX_UNPACKED = 1 << 30  # bytes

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
    np.savez_compressed(buf, Q=state["Q"], meta=np.array(json.dumps(meta)), **arrays)
    return buf.getvalue()


def unpack_checkpoint(blob: bytes) -> dict[str, Any]:
    """:func:`pack_checkpoint`'s state again, from a compressed checkpoint or an
    uncompressed one (every checkpoint written before they were compressed); one that would
    unpack to more than :data:`MAX_UNPACKED` bytes is refused before anything inflates."""
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        total = sum(info.file_size for info in z.infolist())
    if total > MAX_UNPACKED:
        raise ValueError(
            f"it would unpack to {total:,} bytes, more than the {MAX_UNPACKED:,} a checkpoint "
            "may (a zip bomb?)"
        )
    with np.load(io.BytesIO(blob), allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        state = {"Q": data["Q"], **meta}
        if "extra" in meta:
            arrays = {k[2:]: data[k] for k in data.files if k.startswith("x_")}
            state["extra"] = {"meta": meta["extra"], "arrays": arrays}
        return state
