"""A trained policy as one small file: the agent's parameters (no optimiser, environment or novelty state) and the
run's config, so a cell of a results table can be re-evaluated anywhere.

    export_policy("runs/hunting-copl-focal", "policy.npz")      # -> {"file", "sha256", "bytes", "update", ...}
    cfg, params, update = load_agent("policy.npz")              # or a run directory: its newest checkpoint
    python -m copl_jax.evaluate run=policy.npz env=hunting_unseen

The ``.npz`` holds every parameter under its pytree path (``params/<seed axis first>``), float16 by default
(half the bytes; the evaluation of a policy file casts back to float32), plus ``config_json`` and ``update``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

POLICY_FORMAT = 1
_PARAM_PREFIX = "params/"
DTYPES = ("float16", "float32")


def _flatten(tree: Any, prefix: str = "") -> dict[str, np.ndarray]:
    out = {}
    for k, v in tree.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "/"))
        else:
            out[name] = np.asarray(v)
    return out


def _unflatten(flat: dict[str, np.ndarray]) -> dict:
    tree: dict = {}
    for name, v in flat.items():
        node = tree
        *parents, leaf = name.split("/")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = v
    return tree


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def export_policy(run_dir: str | Path, path: str | Path, dtype: str = "float16") -> dict:
    """Write the newest checkpoint's agent parameters of ``run_dir`` to ``path`` (atomically). Returns its manifest
    entry: file name, sha256, bytes, update, env steps per seed, dtype, parameter count."""
    from copl_jax.train.run import load_run

    if dtype not in DTYPES:
        raise ValueError(f"dtype={dtype!r}; accepted: {', '.join(DTYPES)}")
    cfg, params, update = load_run(run_dir)
    flat = {_PARAM_PREFIX + k: v.astype(dtype) for k, v in _flatten(params).items()}
    arrays = dict(flat, config_json=np.frombuffer(json.dumps(cfg.to_dict()).encode(), np.uint8),
                  update=np.int64(update), format=np.int64(POLICY_FORMAT))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        f.write(buf.getvalue())
    os.replace(tmp, path)
    return {"file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size, "update": int(update),
            "env_steps": int(update) * cfg.steps_per_update, "dtype": dtype,
            "parameters": int(sum(v.size for v in flat.values()))}


def load_policy(path: str | Path, expected_sha256: str | None = None):
    """(RunConfig, params as float32 with a leading seed axis, update) from a file written by ``export_policy``."""
    from copl_jax.train.config import RunConfig

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no policy file {path}")
    if expected_sha256 is not None and sha256(path) != expected_sha256:
        raise ValueError(f"{path}: sha256 {sha256(path)} does not match the expected {expected_sha256}")
    with np.load(path) as z:
        if "config_json" not in z.files or "format" not in z.files:
            raise ValueError(f"{path} is not a policy file (no config_json/format); accepted: a file written by "
                             f"copl_jax.policy.export_policy, or a run directory")
        if int(z["format"]) != POLICY_FORMAT:
            raise ValueError(f"{path}: policy format {int(z['format'])}; accepted: {POLICY_FORMAT}")
        cfg = RunConfig.from_dict(json.loads(bytes(z["config_json"]).decode()))
        params = _unflatten({k[len(_PARAM_PREFIX):]: z[k].astype(np.float32) for k in z.files
                             if k.startswith(_PARAM_PREFIX)})
        update = int(z["update"])
    return cfg, params, update


def load_agent(run_or_file: str | Path):
    """``load_policy`` for a ``.npz`` file, ``copl_jax.train.run.load_run`` for a run directory."""
    p = Path(run_or_file)
    if p.suffix == ".npz" or p.is_file():
        return load_policy(p)
    from copl_jax.train.run import load_run

    return load_run(p)
