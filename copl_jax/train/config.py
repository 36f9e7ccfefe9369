"""The run's settings: Hydra composes them from copl_jax/conf/, ``RunConfig.from_config`` checks them.

Config groups (one YAML each under copl_jax/conf/<group>/): env, method, reward, grounding, ppo. Plain keys:
seeds, seed, total_steps, focal_coef, kernel_sigma, novelty_coef, clip_coef, updates_per_chunk, ckpt_every,
out_dir, progress, final_slots, stagger_starts, world.*; ``num_envs`` and the rest of PPO live in ``ppo.*``
(``num_envs=…`` at the top level is accepted as a shortcut for ``ppo.num_envs=…``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from copl_jax.agent.ppo import PpoConfig
from copl_jax.rewards import FOCAL_VARIANTS
from copl_jax.world.tasks import TASKS

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
METHODS = {"copl": "copl", "lcrl_t": "lcrl_t", "lcrl_i": "lcrl_i", "onehot": "onehot", "single": "none"}
REWARDS = FOCAL_VARIANTS + ("mineclip", "ndclip", "sparse")
GROUNDINGS = ("pretrained", "oracle")
# The paper's budgets: 1M env steps for a single task, 2M for the hunting domain, 1.5M for harvest.
DOMAIN_BUDGETS = {"hunting": 2_000_000, "hunting_unseen": 2_000_000, "harvest": 1_500_000,
                  "harvest_unseen": 1_500_000}
SINGLE_TASK_BUDGET = 1_000_000


def default_budget(env: str) -> int:
    return DOMAIN_BUDGETS.get(env, SINGLE_TASK_BUDGET)


def _choice(kind: str, value: str, accepted) -> str:
    if value not in accepted:
        raise ValueError(f"unknown {kind} {value!r}; accepted: {', '.join(accepted)}")
    return value


@dataclasses.dataclass(frozen=True)
class WorldSettings:
    world_size: int = 64
    pool_size: int = 32
    image_height: int = 40
    image_width: int = 64
    seed: int = 0  # the terrain pool's seed (evaluation may use another)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    env: str = "hunting"
    method: str = "copl"
    reward: str = "focal"
    grounding: str = "pretrained"
    grounding_path: str | None = None  # a directory with grounding.npz + manifest.json; None: the shipped one
    ppo: PpoConfig = PpoConfig()
    ppo_preset: str = "default"
    seeds: int = 1
    seed: int = 0
    total_steps: int = SINGLE_TASK_BUDGET  # env steps per seed
    focal_coef: float = 5.0  # lambda
    kernel_sigma: float = 3.0  # kernel sigma = grid size / kernel_sigma (paper 3; ablations 5, 2)
    novelty_coef: float = 0.3
    clip_coef: float = 1.0
    updates_per_chunk: int = 1  # PPO updates inside one jitted call
    ckpt_every: int = 4  # chunks between checkpoints (and whenever the run stops)
    out_dir: str = "runs/default"
    progress: bool = True
    max_minutes: float | None = None  # stop (checkpointed, resumable) after the first chunk past this time
    final_slots: int = 0  # envs per step whose final frame is rendered at an episode end; 0: num_envs // 8 (>= 1)
    stagger_starts: bool = True  # first episodes start at random steps, so time limits do not all fall together
    world: WorldSettings = WorldSettings()

    def __post_init__(self):
        _choice("env", self.env, tuple(TASKS))
        _choice("method", self.method, tuple(METHODS))
        _choice("reward", self.reward, REWARDS)
        _choice("grounding", self.grounding, GROUNDINGS)
        if self.method == "single" and len(TASKS[self.env]) > 1:
            raise ValueError(f"method=single needs a single-task env, but env={self.env!r} has "
                             f"{len(TASKS[self.env])} instructions; accepted: a single task "
                             f"({', '.join(n for n, t in TASKS.items() if len(t) == 1)}) or another method")
        positive = {"seeds": self.seeds, "total_steps": self.total_steps, "updates_per_chunk": self.updates_per_chunk,
                    "ckpt_every": self.ckpt_every, "kernel_sigma": self.kernel_sigma}
        bad = [f"{k}={v}" for k, v in positive.items() if not v > 0]
        if bad:
            raise ValueError(f"{', '.join(bad)}; accepted: > 0")
        if self.focal_coef < 0 or self.novelty_coef < 0 or self.clip_coef < 0:
            raise ValueError("focal_coef, novelty_coef and clip_coef must be >= 0")
        if self.final_slots < 0 or self.final_slots > self.ppo.num_envs:
            raise ValueError(f"final_slots={self.final_slots}; accepted: 0 (auto) to num_envs={self.ppo.num_envs}")

    @property
    def task_rep(self) -> str:
        return METHODS[self.method]

    @property
    def steps_per_update(self) -> int:
        return self.ppo.num_envs * self.ppo.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, -(-self.total_steps // self.steps_per_update))

    @property
    def num_final_slots(self) -> int:
        return self.final_slots or max(1, self.ppo.num_envs // 8)

    @classmethod
    def from_config(cls, cfg: Any) -> RunConfig:
        """From a Hydra/OmegaConf config (or a plain nested dict) as composed from copl_jax/conf."""
        from omegaconf import OmegaConf

        d = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else dict(cfg)
        d.pop("hydra", None)
        ppo = dict(d.pop("ppo"))
        preset = ppo.pop("name", "default")
        if d.get("num_envs") is not None:
            ppo["num_envs"] = d["num_envs"]
        d.pop("num_envs", None)
        env = d.pop("env")
        total = d.pop("total_steps", None)
        fields = {f.name for f in dataclasses.fields(cls)}
        world = WorldSettings(**d.pop("world", {}))
        method, reward, grounding = d.pop("method"), d.pop("reward"), d.pop("grounding")
        unknown = sorted(set(d) - fields)
        if unknown:
            raise ValueError(f"unknown setting(s) {', '.join(unknown)}; accepted: {', '.join(sorted(fields))}")
        ppo_fields = {f.name for f in dataclasses.fields(PpoConfig)}
        bad_ppo = sorted(set(ppo) - ppo_fields)
        if bad_ppo:
            raise ValueError(f"unknown PPO setting(s) {', '.join(bad_ppo)}; accepted: {', '.join(sorted(ppo_fields))}")
        return cls(env=env["name"], method=method["name"], reward=reward["name"], grounding=grounding["name"],
                   grounding_path=grounding.get("path"), ppo=PpoConfig(**ppo), ppo_preset=preset,
                   total_steps=int(total if total is not None else env.get("total_steps", default_budget(env["name"]))),
                   world=world, **d)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        d = dict(d)
        return cls(ppo=PpoConfig(**d.pop("ppo")), world=WorldSettings(**d.pop("world")), **d)


def compose(overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """The Hydra config for ``overrides`` (``["env=hunt_cow", "seeds=2"]``) without running anything."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return hydra_compose(config_name="config", overrides=list(overrides))


def run_config(overrides: list[str] | tuple[str, ...] = ()) -> RunConfig:
    return RunConfig.from_config(compose(overrides))
