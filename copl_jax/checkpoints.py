"""Orbax checkpoints of a state pytree, shared by the trainer (``train/run.py``) and grounding pretraining.

    manager = checkpoint_manager(out_dir, keep=2)          # OUT/checkpoints/<step>/
    manager.save(step, args=ocp.args.StandardSave(state)); manager.wait_until_finished()
    state = restore(manager, template)                      # the newest checkpoint shaped like template; None if none
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp


def checkpoint_manager(out: str | Path, keep: int) -> ocp.CheckpointManager:
    """The manager of ``out/checkpoints``, keeping the newest ``keep`` steps."""
    # orbax writes each step into a temporary directory and renames it when complete: atomic on a POSIX disk
    return ocp.CheckpointManager(Path(out).absolute() / "checkpoints", options=ocp.CheckpointManagerOptions(
        max_to_keep=keep, create=True))


def restore(manager: ocp.CheckpointManager, template: Any, step: int | None = None,
            mismatch: str = "this state (another model or copl_jax version?)", advice: str = "") -> Any | None:
    """Checkpoint ``step`` (default: the newest) shaped like ``template`` (arrays or ``jax.ShapeDtypeStruct``s);
    None if there is none. A checkpoint of another tree is refused with a ValueError naming it, ``mismatch`` (what
    it does not fit) and ``advice`` (the way out)."""
    step = manager.latest_step() if step is None else step
    if step is None:
        return None
    abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), template)
    try:
        return manager.restore(step, args=ocp.args.StandardRestore(abstract))
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"checkpoint {step} in {manager.directory} does not fit {mismatch}: {err}."
                         + (f" {advice}" if advice else "")) from err
