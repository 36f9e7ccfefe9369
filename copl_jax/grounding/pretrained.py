"""Shipped grounding weights: a flat ``.npz`` of the params pytree plus ``manifest.json`` (config, command, seed,
steps, wall time, evaluation figures and the weights' sha256).

    params = load_pretrained()                  # copl_jax/grounding/assets/, no network; checks the checksum
    save_pretrained(params, directory, info)    # what pretrain.py does at the end of a run

The arrays are stored under their pytree paths ("image/weights/block0/attn/q_proj/kernel", ...); the configs
travel in the manifest and rebuild the tree with ``init_grounding`` (shapes only, via ``jax.eval_shape``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

from copl_jax.grounding.clip import GroundingConfig, GroundingParams, init_grounding
from copl_jax.grounding.temporal import TemporalConfig
from copl_jax.grounding.text import TextConfig
from copl_jax.grounding.vit import ViTConfig

ASSETS = Path(__file__).with_name("assets")
WEIGHTS_FILE = "grounding.npz"
MANIFEST_FILE = "manifest.json"


class ChecksumError(ValueError):
    """The weights file does not match the checksum its manifest records."""


def config_to_dict(config: GroundingConfig) -> dict[str, Any]:
    return dataclasses.asdict(config)


def config_from_dict(d: dict[str, Any]) -> GroundingConfig:
    """Inverse of ``config_to_dict`` (JSON turns tuples into lists; the configs want tuples)."""

    def build(cls, fields):
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})

    return GroundingConfig(image=build(ViTConfig, d["image"]), temporal=build(TemporalConfig, d["temporal"]),
                           text=build(TextConfig, d["text"]))


def _path_name(path) -> str:
    parts = []
    for p in path:
        parts.append(str(getattr(p, "key", getattr(p, "name", getattr(p, "idx", p)))))
    return "/".join(parts)


def flatten_params(params: GroundingParams) -> dict[str, np.ndarray]:
    """{path name: array} of every leaf."""
    leaves = jax.tree_util.tree_flatten_with_path(params)[0]
    return {_path_name(path): np.asarray(leaf) for path, leaf in leaves}


def unflatten_params(arrays: dict[str, np.ndarray], config: GroundingConfig) -> GroundingParams:
    """Arrays by path name -> GroundingParams of ``config``; shapes and dtypes are checked against a fresh tree."""
    template = jax.eval_shape(lambda: init_grounding(jax.random.PRNGKey(0), config))
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    names = [_path_name(path) for path, _ in leaves]
    missing, extra = sorted(set(names) - set(arrays)), sorted(set(arrays) - set(names))
    if missing or extra:
        raise ValueError(f"weights do not fit the config: missing {missing[:5]}, unexpected {extra[:5]}")
    out = []
    for name, (_, spec) in zip(names, leaves):
        a = arrays[name]
        if a.shape != spec.shape or a.dtype != spec.dtype:
            raise ValueError(f"{name}: stored {a.shape} {a.dtype}, config wants {spec.shape} {spec.dtype}")
        out.append(jax.device_put(a))  # not jnp.asarray: that compiles a program per array
    return jax.tree_util.tree_unflatten(treedef, out)


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic_write(path: Path, write) -> None:
    # write to a temporary file beside the target, then rename: a reader never sees half a file
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; shipped files must be readable by all
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def save_pretrained(params: GroundingParams, directory: str | os.PathLike, info: dict[str, Any]) -> Path:
    """Write ``grounding.npz`` and ``manifest.json`` (``info`` plus config and sha256) into ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = directory / WEIGHTS_FILE

    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **flatten_params(params))

    _atomic_write(weights, write_npz)
    manifest = dict(info, config=config_to_dict(params.config), weights=WEIGHTS_FILE, sha256=sha256(weights))
    write_manifest(directory, manifest)
    return weights


def write_manifest(directory: str | os.PathLike, manifest: dict[str, Any]) -> None:
    path = Path(directory) / MANIFEST_FILE

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(manifest, f, indent=2)
            f.write("\n")

    _atomic_write(path, write)


def read_manifest(directory: str | os.PathLike = ASSETS) -> dict[str, Any]:
    with open(Path(directory) / MANIFEST_FILE) as f:
        return json.load(f)


def load_pretrained(directory: str | os.PathLike = ASSETS) -> GroundingParams:
    """The shipped (or any saved) grounding weights; ``ChecksumError`` if the file and the manifest disagree."""
    directory = Path(directory)
    accepted = (f"accepted: a directory with {WEIGHTS_FILE} and {MANIFEST_FILE} (python -m "
                "copl_jax.grounding.pretrain export=DIR writes one)")
    if not directory.is_dir():
        raise FileNotFoundError(f"grounding weights {directory}: "
                                f"{'not a directory' if directory.exists() else 'no such directory'}; {accepted}")
    if not (directory / MANIFEST_FILE).is_file():
        raise FileNotFoundError(f"grounding weights {directory}: no {MANIFEST_FILE} in it; {accepted}")
    try:
        manifest = read_manifest(directory)
    except json.JSONDecodeError as e:
        raise ValueError(f"{directory / MANIFEST_FILE} is not JSON ({e}); {accepted}") from None
    missing = [k for k in ("weights", "sha256", "config") if k not in manifest]
    if missing:
        raise ValueError(f"{directory / MANIFEST_FILE} lacks {', '.join(missing)}; accepted: a manifest written by "
                         "save_pretrained")
    weights = directory / manifest["weights"]
    if not weights.is_file():
        raise FileNotFoundError(f"{weights}, named by {directory / MANIFEST_FILE}, does not exist; {accepted}")
    digest = sha256(weights)
    if digest != manifest["sha256"]:
        raise ChecksumError(f"{weights} has sha256 {digest}, but {directory / MANIFEST_FILE} records "
                            f"{manifest['sha256']}")
    with np.load(weights) as f:
        arrays = {k: f[k] for k in f.files}
    return unflatten_params(arrays, config_from_dict(manifest["config"]))
