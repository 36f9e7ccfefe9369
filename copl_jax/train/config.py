"""The run's settings: Hydra composes them from copl_jax/conf/, ``RunConfig`` checks them.

Config groups (one YAML each under copl_jax/conf/<group>/): env, method, reward, grounding, ppo. Plain keys:
seeds, seed, total_steps, focal_coef, kernel_sigma, novelty_coef, clip_coef, updates_per_chunk, ckpt_every,
out_dir, progress, final_slots, stagger_starts, world.*; ``num_envs`` and the rest of PPO live in ``ppo.*``
(``num_envs=…`` at the top level is accepted as a shortcut for ``ppo.num_envs=…``).

Every value is checked before anything is built: ``run_config(overrides)`` refuses an unknown group option or key
(``check_overrides``), and ``RunConfig`` / ``WorldSettings`` / ``PpoConfig`` refuse a value of the wrong type or
out of range (the tables ``RUN_KEYS``, ``WORLD_KEYS``, ``PPO_KEYS``), each in one line naming the key, the value and
what is accepted (``UsageError``, a ``ValueError``). The values are checked, never converted, so a run's
``config.json`` holds exactly what was given. ``train_help()`` is ``python -m copl_jax.train --help``.
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path
from typing import Any

from copl_jax import cli
from copl_jax.agent.ppo import PPO_KEYS, PpoConfig
from copl_jax.rewards import REWARD_NAMES
from copl_jax.world.tasks import TASKS
from copl_jax.world.terrain import SPAWN_MARGIN

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
METHODS = {"copl": "copl", "lcrl_t": "lcrl_t", "lcrl_i": "lcrl_i", "onehot": "onehot", "single": "none"}
REWARDS = REWARD_NAMES  # the config's reward group, one YAML per reward object
GROUNDINGS = ("pretrained", "oracle")
# The paper's budgets: 1M env steps for a single task, 2M for the hunting domain, 1.5M for harvest.
DOMAIN_BUDGETS = {"hunting": 2_000_000, "hunting_unseen": 2_000_000, "harvest": 1_500_000,
                  "harvest_unseen": 1_500_000}
SINGLE_TASK_BUDGET = 1_000_000
GROUPS = ("env", "method", "reward", "grounding", "ppo")
GROUNDING_FILES = ("grounding.npz", "manifest.json")

class DeviceCount(cli.Type):
    """``devices``: a count, or ``all`` (every device JAX sees, on every host of a distributed run)."""

    metavar = "N|all"

    def parse(self, text: str) -> int | str:
        return "all" if text.strip() == "all" else cli.Int(ge=1).parse(text)

    def check(self, value: Any) -> Any:
        return value if value == "all" else cli.Int(ge=1).check(value)

    def describe(self) -> str:
        return "an int >= 1, or all"


# What each plain setting accepts; the names are RunConfig's fields and the command line's keys.
RUN_KEYS = (
    cli.Key("seeds", cli.Int(ge=1), help="seeds trained side by side in one program (vmapped)"),
    cli.Key("seed", cli.Int(ge=0), help="the first seed; seed s of the run uses seed + s"),
    cli.Key("total_steps", cli.Int(ge=1), help="env steps per seed; null: the env's paper budget"),
    cli.Key("focal_coef", cli.Float(ge=0), help="lambda, the focal reward's weight"),
    cli.Key("kernel_sigma", cli.Float(gt=0), help="Gaussian kernel sigma = grid size / kernel_sigma"),
    cli.Key("novelty_coef", cli.Float(ge=0), help="ND_CLIP coefficient"),
    cli.Key("clip_coef", cli.Float(ge=0), help="MineCLIP reward coefficient"),
    cli.Key("updates_per_chunk", cli.Int(ge=1), help="PPO updates per jitted call (more: fewer host round trips)"),
    cli.Key("ckpt_every", cli.Int(ge=1), help="chunks between checkpoints (and at the end, at max_minutes)"),
    cli.Key("out_dir", cli.Path(), help="the run directory; running again on it resumes the run"),
    cli.Key("progress", cli.Bool(), help="a progress bar"),
    cli.Key("max_minutes", cli.Optional(cli.Float(ge=0)),
            help="stop after the first chunk past this long (checkpointed; run again to resume)"),
    cli.Key("final_slots", cli.Int(ge=0), help="episode ends per step whose last frame is rendered; 0: num_envs // 8"),
    cli.Key("stagger_starts", cli.Bool(), help="first episodes start at random steps"),
    cli.Key("ppo_preset", cli.Str(), help="the ppo group's option the PPO settings came from"),
    cli.Key("devices", DeviceCount(), help="devices the run's seeds and envs are split over (all: every device of "
                                          "every host); num_envs must divide evenly"),
)
GROUNDING_PATH_KEY = cli.Key("grounding.path", cli.Optional(cli.Path(what="a directory with grounding.npz and "
                                                                              "manifest.json")),
                             help="the grounding model's weights; null: the one shipped in copl_jax/grounding/assets")
NUM_ENVS_KEY = cli.Key("num_envs", cli.Optional(cli.Int(ge=1)), help="shortcut for ppo.num_envs")
WORLD_KEYS = (
    cli.Key("world_size", cli.Int(ge=2 * SPAWN_MARGIN + 4), help="columns along x and z"),
    cli.Key("pool_size", cli.Int(ge=1), help="pre-generated worlds per biome"),
    cli.Key("image_height", cli.Int(ge=1), help="frame height; must match the grounding model's input"),
    cli.Key("image_width", cli.Int(ge=1), help="frame width; must match the grounding model's input"),
    cli.Key("seed", cli.Int(ge=0), help="the terrain pool's seed"),
)


def default_budget(env: str) -> int:
    return DOMAIN_BUDGETS.get(env, SINGLE_TASK_BUDGET)


def _choice(kind: str, value: str, accepted) -> str:
    if value not in accepted:
        raise cli.UsageError(f"unknown {kind} {value!r}; accepted: {', '.join(accepted)}")
    return value


@dataclasses.dataclass(frozen=True)
class WorldSettings:
    world_size: int = 64
    pool_size: int = 32
    image_height: int = 40
    image_width: int = 64
    seed: int = 0  # the terrain pool's seed (evaluation may use another)

    def __post_init__(self):
        cli.check_fields(self, WORLD_KEYS, prefix="world.")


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
    devices: int | str = 1  # devices the seeds and envs are split over (copl_jax/train/sharding.py); "all": every one

    def __post_init__(self):
        # types and ranges first, so that a value such as "abc" is named before any comparison trips on it
        cli.check_fields(self, RUN_KEYS)
        GROUNDING_PATH_KEY.check(self.grounding_path)
        for name, cls in (("ppo", PpoConfig), ("world", WorldSettings)):
            if not isinstance(getattr(self, name), cls):
                raise cli.UsageError(f"{name}={getattr(self, name)!r}; accepted: a {cls.__name__}")
        _choice("env", self.env, tuple(TASKS))
        _choice("method", self.method, tuple(METHODS))
        _choice("reward", self.reward, REWARDS)
        _choice("grounding", self.grounding, GROUNDINGS)
        if self.method == "single" and len(TASKS[self.env]) > 1:
            raise cli.UsageError(f"method=single needs a single-task env, but env={self.env!r} has "
                             f"{len(TASKS[self.env])} instructions; accepted: a single task "
                             f"({', '.join(n for n, t in TASKS.items() if len(t) == 1)}) or another method")
        if isinstance(self.devices, int) and self.devices > 1:  # "all" is checked once the devices are known
            from copl_jax.train.sharding import mesh_shape

            mesh_shape(self.devices, self.seeds, self.ppo.num_envs)
        if self.final_slots > self.ppo.num_envs:
            raise cli.UsageError(f"final_slots={self.final_slots}; accepted: 0 (auto) to num_envs={self.ppo.num_envs}")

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
        """From a Hydra/OmegaConf config (or a plain nested dict) as composed from copl_jax/conf.

        Refuses (``UsageError``, one line) unknown keys, values of the wrong type or out of range, and a
        ``grounding.path`` that is not a directory holding grounding.npz and manifest.json."""
        from omegaconf import OmegaConf

        d = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else dict(cfg)
        d.pop("hydra", None)
        ppo = dict(d.pop("ppo"))
        preset = ppo.pop("name", "default")
        if NUM_ENVS_KEY.check(d.get("num_envs")) is not None:
            ppo["num_envs"] = d["num_envs"]
        d.pop("num_envs", None)
        env = d.pop("env")
        total = d.pop("total_steps", None)
        key = "total_steps"
        if total is None:
            total, key = env.get("total_steps", default_budget(env["name"])), "env.total_steps"
        fields = {f.name for f in dataclasses.fields(cls)}
        world = dict(d.pop("world", {}))
        method, reward, grounding = d.pop("method"), d.pop("reward"), d.pop("grounding")
        for where, given, accepted in (("", d, fields), ("world.", world, [k.name for k in WORLD_KEYS]),
                                       ("ppo.", ppo, [k.name for k in PPO_KEYS])):
            unknown = sorted(set(given) - set(accepted))
            if unknown:
                raise cli.UsageError(f"unknown setting(s) {', '.join(where + k for k in unknown)}; accepted: "
                                     f"{', '.join(where + k for k in sorted(accepted))}")
        if isinstance(total, float) and total.is_integer():  # total_steps=1e6 arrives as a float
            total = int(total)
        cli.Key(key, cli.Int(ge=1)).check(total)
        path = grounding.get("path")
        check_grounding_path(path)
        return cls(env=env["name"], method=method["name"], reward=reward["name"], grounding=grounding["name"],
                   grounding_path=path, ppo=PpoConfig(**ppo), ppo_preset=preset, total_steps=int(total),
                   world=WorldSettings(**world), **d)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        d = dict(d)
        return cls(ppo=PpoConfig(**d.pop("ppo")), world=WorldSettings(**d.pop("world")), **d)


def check_grounding_path(path: str | None) -> None:
    """``grounding.path`` is null or a directory holding grounding.npz and manifest.json."""
    GROUNDING_PATH_KEY.check(path)
    if path is None:
        return
    accepted = "a directory with grounding.npz and manifest.json (pretrain export=DIR), or null for the shipped one"
    where = Path(path)
    if not where.is_dir():
        raise cli.UsageError(f"grounding.path={path}: {'not a directory' if where.exists() else 'no such directory'}"
                             f"; accepted: {accepted}")
    missing = [f for f in GROUNDING_FILES if not (where / f).is_file()]
    if missing:
        raise cli.UsageError(f"grounding.path={path}: no {' or '.join(missing)} in it; accepted: {accepted}")


def group_options(group: str) -> dict[str, str]:
    """{option: its YAML's first comment line} of a config group, sorted by name."""
    options = {}
    for path in sorted((CONF_DIR / group).glob("*.yaml")):
        first = path.read_text().splitlines()[:1]
        options[path.stem] = first[0].lstrip("# ").strip() if first and first[0].startswith("#") else ""
    return options


def _flat_keys(tree: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flat_keys(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def default_settings() -> dict[str, Any]:
    """Every settable key of the default composition (``ppo.lr``, ``world.seed``, ...) -> its value there,
    interpolations unresolved (``out_dir``: ``runs/${env.name}-...``)."""
    from omegaconf import OmegaConf

    tree = OmegaConf.to_container(compose(), resolve=False)
    tree.pop("hydra", None)
    return _flat_keys(tree)


def check_overrides(overrides: list[str] | tuple[str, ...]) -> None:
    """Refuse, in one line, an override Hydra cannot parse, an unknown group option and an unknown key, before
    Hydra composes (whose own messages span many lines). Values are checked later, by ``RunConfig``."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    known: set[str] | None = None
    for item in overrides:
        try:
            (ov,) = parser.parse_overrides([item])
        except HydraException as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise cli.UsageError(f"bad override {item!r} ({first}); accepted: key=value") from None
        key = ov.key_or_group
        if key == "hydra" or key.startswith(("hydra.", "hydra/")):
            continue  # Hydra's own settings: Hydra checks them
        if ov.is_sweep_override():
            raise cli.UsageError(f"{item}: a sweep of several values; accepted: one value per key (a sweep needs "
                                 f"python -m copl_jax.train -m ...)")
        if ov.type in (OverrideType.ADD, OverrideType.FORCE_ADD, OverrideType.DEL):
            continue  # +key / ~key: RunConfig.from_config names what does not fit
        if key in GROUPS:
            cli.Key(key, cli.Choice(*group_options(key))).check(ov.value())
            continue
        known = known if known is not None else set(default_settings())
        if key not in known:
            names = [f"{g}=" for g in GROUPS] + [f"{k}=" for k in sorted(known) if k.split(".")[-1] != "name"]
            raise cli.UsageError(f"unknown key {key!r}; accepted keys: {', '.join(names)}")


def compose(overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """The Hydra config for ``overrides`` (``["env=hunt_cow", "seeds=2"]``) without running anything."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return hydra_compose(config_name="config", overrides=list(overrides))


def run_config(overrides: list[str] | tuple[str, ...] = ()) -> RunConfig:
    """The checked ``RunConfig`` of command-line ``overrides``; ``UsageError`` (one line) for any bad item."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    check_overrides(overrides)
    try:
        cfg = compose(overrides)
        return RunConfig.from_config(cfg)
    except (HydraException, OmegaConfBaseException) as e:  # what check_overrides cannot see, e.g. ${bad} values
        where = getattr(e, "full_key", None)
        raise cli.UsageError((f"{where}: " if where else "") + cli.one_line(e)) from None


def train_help() -> str:
    """``python -m copl_jax.train --help``: the groups with their options and every key with its type and default."""
    defaults = default_settings()
    lines = ["usage: python -m copl_jax.train [group=option ...] [key=value ...]", "",
             textwrap.fill("Train the PPO-GRU agent on a task set of the voxel world; the run directory (out_dir) "
                           "holds config.json, metrics.csv and checkpoints, and running the same command again "
                           "resumes it.", 110), "",
             "config groups (copl_jax/conf/GROUP/OPTION.yaml):"]
    for group in GROUPS:
        lines.append(f"  {group}=NAME    default {defaults.get(f'{group}.name')}")
        options = group_options(group)
        width = max(map(len, options))
        lines += [f"      {name:{width}}  {text}" for name, text in options.items()]
    # in config.yaml's order: the plain keys, then world.*, grounding.path and ppo.*
    special = {k.name: k for k in RUN_KEYS if k.name != "ppo_preset"}
    special.update(total_steps=dataclasses.replace(special["total_steps"], type=cli.Optional(cli.Int(ge=1))),
                   num_envs=NUM_ENVS_KEY, **{"grounding.path": GROUNDING_PATH_KEY})
    special.update({f"world.{k.name}": dataclasses.replace(k, name=f"world.{k.name}") for k in WORLD_KEYS})
    special.update({f"ppo.{k.name}": dataclasses.replace(k, name=f"ppo.{k.name}") for k in PPO_KEYS})
    rank = {"world": 1, "grounding": 2, "ppo": 3}
    names = sorted((k for k in defaults if k in special), key=lambda k: rank.get(k.split(".")[0], 0) if "." in k else 0)
    keys = [dataclasses.replace(special[k], default=defaults[k]) for k in names]
    lines += ["", "keys:", cli.key_table(keys), "",
              textwrap.fill("Bad values are refused before anything is built, in one line. Errors during a run print "
                            f"one line too; {cli.DEBUG_VARIABLES[0]}=1 (or HYDRA_FULL_ERROR=1) shows the traceback. "
                            "Hydra's own flags still work: --cfg job prints the composed config, --hydra-help lists "
                            "Hydra's options, -m sweeps.", 110),
              "", "examples:",
              "  python -m copl_jax.train env=hunt_cow reward=focal seeds=2 total_steps=500000",
              "  python -m copl_jax.train env=hunting ppo=paper ppo.lr=3e-4 max_minutes=60 out_dir=runs/h1"]
    return "\n".join(lines)
