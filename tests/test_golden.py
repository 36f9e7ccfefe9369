"""Golden numbers: fixed seeds through every layer, compared with tests/golden.json.

What a refactor must leave alone: a few auto-resetting steps of every task set, one rendered frame, the shipped
grounding model's confidence map of that frame and the rewards on it, and two PPO updates of a tiny trainer (its
metrics, parameter checksums and the layout of the state a checkpoint stores). Ints compare exactly, floats to
``RTOL``. Regenerate only for a change meant to alter behaviour:

    python tests/test_golden.py --regenerate
"""

from __future__ import annotations

import json
import sys
import zlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax import rewards
from copl_jax.world import TASKS, make
from copl_jax.world.physics import INTERACT, MOVE

GOLDEN = Path(__file__).with_name("golden.json")
# floats to RTOL, not exactly: the trainer's initial parameters differ in the last bits from run to run (~1e-6
# relative in their sums), and two PPO updates carry that on
RTOL, ATOL = 1e-5, 1e-7
NUM_ENVS, NUM_STEPS = 2, 5
WORLD = dict(world_size=36, pool_size=2)  # the smallest world make accepts, to keep terrain generation cheap
# (movement, interaction) per step and env: walking, turning, attacking and using
ACTIONS = np.array([
    [[MOVE["forward"], INTERACT["attack"]], [MOVE["yaw_left"], INTERACT["use"]]],
    [[MOVE["yaw_right"], INTERACT["noop"]], [MOVE["forward"], INTERACT["attack"]]],
    [[MOVE["jump"], INTERACT["use"]], [MOVE["pitch_down"], INTERACT["attack"]]],
    [[MOVE["pitch_down"], INTERACT["attack"]], [MOVE["sprint"], INTERACT["noop"]]],
    [[MOVE["left"], INTERACT["attack"]], [MOVE["back"], INTERACT["use"]]],
], np.int32)
# A one-block ViT at the world's 40 x 64 frames with oracle maps, so the focal reward is not zero everywhere
TINY_TRAINER = ["env=hunt_cow", "grounding=oracle", "num_envs=4", "ppo.num_steps=10", "ppo.minibatches=2",
                "ppo.epochs=2", "updates_per_chunk=2", "total_steps=80", "world.world_size=40", "world.pool_size=2",
                "progress=false"]


def _f(x) -> float:
    return float(np.asarray(x, np.float64).sum())


def _checksum(tree) -> dict:
    """Plain and position-weighted sums over every leaf (a swapped or shifted entry changes the second)."""
    leaves = [np.asarray(x, np.float64).ravel() for x in jax.tree.leaves(tree)]
    return {"sum": float(sum(x.sum() for x in leaves)),
            "abs": float(sum(np.abs(x).sum() for x in leaves)),
            "weighted": float(sum((x * np.linspace(1.0, 2.0, x.size)).sum() for x in leaves if x.size))}


def _layout(tree) -> list[str]:
    return [f"{jax.tree_util.keystr(path)} {tuple(x.shape)} {x.dtype}"
            for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]]


# ---------------------------------------------------------------------------------------------------- world
@jax.jit
def _run_steps(env_and_params, key, actions):
    env, params = env_and_params.env, env_and_params.params
    k_reset, k_steps = jax.random.split(key)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, NUM_ENVS), params)
    # the second env starts two steps before its time limit, so the auto-reset runs within the window
    limit = params.tasks.max_steps[state.task_id]
    state = state.replace(step_count=state.step_count.at[1].set(limit[1] - 2))
    first = state

    def body(state, inputs):
        k, action = inputs
        obs, state, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k, NUM_ENVS), state, action, params)
        record = dict(reward=reward, terminated=terminated, truncated=truncated, task_id=state.task_id,
                      step_count=state.step_count, agent_pos=state.agent.pos.sum(-1), yaw=state.agent.yaw,
                      pitch=state.agent.pitch, health=state.agent.health,
                      mob_pos=state.mobs.pos.sum((-1, -2)), mobs_alive=state.mobs.alive.sum(-1),
                      mob_health=state.mobs.health.sum(-1), inventory=state.agent.inventory.sum(-1),
                      drops_alive=state.drops.alive.sum(-1), blocks=state.blocks.astype(jnp.int32).sum((1, 2, 3)),
                      voxels=obs.voxels.sum(-1), compass=obs.compass.sum(-1), gps=obs.gps.sum(-1),
                      target_distance=info["target_distance"],
                      final_gps=info["final_observation"].gps.sum(-1))
        return state, record

    _, records = jax.lax.scan(body, state, (jax.random.split(k_steps, NUM_STEPS), actions))
    start = dict(task_id=first.task_id, agent_pos=first.agent.pos.sum(-1), yaw=first.agent.yaw,
                 mob_pos=first.mobs.pos.sum((-1, -2)), mob_kinds=first.mobs.kind.sum(-1),
                 blocks=first.blocks.astype(jnp.int32).sum((1, 2, 3)))
    return start, records


class _EnvAndParams:
    """(env, params) as one pytree with the env static. VoxelWorld's methods read only ``params`` (its
    instructions are for display), so task sets of the same shapes share one compile: 4 instead of 13."""

    def __init__(self, env, params):
        self.env, self.params = env, params


class _SameBehaviour:
    def __init__(self, env):
        self.env = env

    def __eq__(self, other):
        return isinstance(other, _SameBehaviour) and type(other.env) is type(self.env)

    def __hash__(self):
        return hash(type(self.env))


jax.tree_util.register_pytree_node(_EnvAndParams, lambda e: ((e.params,), _SameBehaviour(e.env)),
                                   lambda aux, children: _EnvAndParams(aux.env, children[0]))


def _plain(tree) -> dict:
    return {k: np.asarray(v).tolist() for k, v in tree.items()}


def world_numbers(task: str) -> dict:
    env, params = make(task, **WORLD)
    key = jax.random.PRNGKey(zlib.crc32(task.encode()) % 2 ** 31)
    start, records = _run_steps(_EnvAndParams(env, params), key, jnp.asarray(ACTIONS))
    return {"terrain": int(np.asarray(params.terrain, np.int64).sum()),
            "ground": int(np.asarray(params.ground_height, np.int64).sum()),
            "start": _plain(start), "steps": _plain(records)}


# ---------------------------------------------------------------------------------------------------- frame
def golden_scene():
    """hunt_cow at a fixed reset with its cow moved 3 blocks in front of the agent: (state, params)."""
    env, params = make("hunt_cow", **WORLD)
    state = jax.jit(env.reset_state)(jax.random.PRNGKey(7), params)
    yaw = np.deg2rad(float(state.agent.yaw))
    cow = np.asarray(state.agent.pos) + 3.0 * np.array([-np.sin(yaw), 0.0, np.cos(yaw)], np.float32)
    mobs = state.mobs.replace(pos=state.mobs.pos.at[0].set(jnp.asarray(cow, jnp.float32)))
    return state.replace(mobs=mobs, agent=state.agent.replace(pitch=jnp.float32(15.0))), params


def render_numbers(state, params) -> tuple[dict, np.ndarray, np.ndarray]:
    from copl_jax.world.render import render

    rgb, seg = jax.jit(render)(state, params)
    rgb, seg = np.asarray(rgb), np.asarray(seg)
    pixels = [(0, 0), (10, 20), (20, 32), (25, 40), (39, 63)]
    numbers = {"shape": list(rgb.shape), "rgb_sum": int(rgb.astype(np.int64).sum()),
               "rgb_channel_sums": rgb.astype(np.int64).sum((0, 1)).tolist(),
               "rgb_weighted": int((rgb.astype(np.int64) * np.arange(rgb.size).reshape(rgb.shape) % 9973).sum()),
               "seg_sum": int(seg.astype(np.int64).sum()), "seg_counts": np.bincount(seg.ravel()).tolist(),
               "pixels": [rgb[r, c].tolist() for r, c in pixels], "seg_pixels": [int(seg[r, c]) for r, c in pixels]}
    return numbers, rgb, seg


def grounding_numbers(state, rgb, seg) -> dict:
    from copl_jax.grounding import clip
    from copl_jax.grounding.confidence import oracle_confidence_map
    from copl_jax.grounding.pretrained import load_pretrained
    from copl_jax.grounding.targets import target_class_ids
    from copl_jax.train.rollout import NoveltyPredictor, ground, make_grounder

    gparams = load_pretrained()
    vit = gparams.image.config
    grid = (vit.image_hw[0] // vit.patch, vit.image_hw[1] // vit.patch)
    g = make_grounder(gparams, TASKS["hunt_cow"], grid, 3.0, oracle=False)
    task_id = jnp.asarray(state.task_id)[None]
    view = jax.jit(ground)(g, jnp.asarray(rgb)[None], jnp.asarray(seg)[None], task_id)
    raw, reward_map = np.asarray(view.raw_map[0]), np.asarray(view.reward_map[0])
    focal = rewards.focal_reward(view.reward_map, g.kernel)
    variants = {v: [float(x[0]) for x in rewards.focal_variant(v, view.raw_map, view.reward_map, g.kernel,
                                                                jnp.full((1,), 0.01))]
                for v in rewards.FOCAL_VARIANTS}
    # MineCLIP: a window of black frames ending in this one; ND_CLIP: a fresh predictor on the pooled frame
    window = jnp.concatenate([jnp.broadcast_to(g.zero_frame_emb, (1, 15, g.zero_frame_emb.shape[-1])),
                              view.image_emb[:, None]], axis=1)
    video = jax.jit(clip.encode_video)(gparams, window)
    mineclip = jax.vmap(rewards.clip_reward, in_axes=(0, 0, None))(video, g.prompts[task_id], g.words.logit_scale)
    net = NoveltyPredictor(g.zero_frame_emb.shape[-1])
    nov_params = net.init(jax.random.PRNGKey(3), view.pooled)
    novelty, moments = rewards.novelty_reward(net.apply(nov_params, view.pooled), view.image_emb,
                                              rewards.RunningMoments.create())
    oracle = oracle_confidence_map(jnp.asarray(seg), jnp.asarray(target_class_ids("cow")), vit.patch)
    return {"raw_map": {"sum": _f(raw), "max": float(raw.max()), "rows": raw.sum(1).tolist(),
                        "centre": raw[grid[0] // 2, grid[1] // 2 - 2:grid[1] // 2 + 2].tolist()},
            "reward_map": reward_map.astype(int).ravel().tolist(),
            "image_emb": {"sum": _f(view.image_emb), "head": np.asarray(view.image_emb[0, :4]).tolist()},
            "pooled": _f(view.pooled), "kernel": _f(g.kernel), "focal": float(focal[0]), "focal_variants": variants,
            "text": {"task_text": _checksum(g.task_text), "prompts": _checksum(g.prompts),
                     "words_target": _checksum(g.words.target), "words_negative": _checksum(g.words.negative),
                     "zero_frame": _checksum(g.zero_frame_emb)},
            "mineclip": float(mineclip[0]), "video": _f(video), "novelty": float(novelty[0]),
            "novelty_moments": [float(moments.mean), float(moments.var), float(moments.count)],
            "oracle_map": _f(oracle)}


def frame_numbers() -> dict:
    state, params = golden_scene()
    render, rgb, seg = render_numbers(state, params)
    return {"render": render, "grounding": grounding_numbers(state, rgb, seg)}


# ---------------------------------------------------------------------------------------------------- trainer
def trainer_numbers(tmp_dir: str) -> dict:
    from copl_jax.grounding.clip import GroundingConfig, init_grounding
    from copl_jax.grounding.vit import ViTConfig
    from copl_jax.train import Trainer, run_config

    tiny = GroundingConfig(image=ViTConfig(image_hw=(40, 64), patch=4, width=16, depth=1, heads=2, embed_dim=64))
    trainer = Trainer(run_config(TINY_TRAINER + [f"out_dir={tmp_dir}"]),
                      grounding_params=init_grounding(jax.random.PRNGKey(0), tiny))
    trainer.compile()  # both programs, the init's compile beside the chunk's trace (as train() does)
    runner = trainer.init_seeds()
    layout = _layout(runner)
    init = {"params": _checksum(runner.params), "env": _checksum(runner.env), "key": np.asarray(runner.key).tolist()}
    # three envs near their time limits, so episodes end inside the window: two at once (one final-frame slot, so
    # one bootstraps from V(s_t)), one later; their next episodes start from the auto-reset
    state = runner.env.env_state
    left = jnp.asarray([[3, 3, 8, 0]])
    limit = trainer.env_params.tasks.max_steps[state.task_id]
    state = state.replace(step_count=jnp.where(left > 0, limit - left, state.step_count).astype(jnp.int32))
    runner = runner.replace(env=runner.env.replace(env_state=state))
    runner, metrics = trainer.chunk(runner)
    metrics = {k: np.asarray(v).tolist() for k, v in jax.device_get(metrics).items()}
    return {"layout": layout, "init": init, "metrics": metrics, "update": np.asarray(runner.update).tolist(),
            "params": _checksum(runner.params), "opt_state": _checksum(runner.opt_state),
            "env": {"hidden": _checksum(runner.env.hidden), "reward": _checksum(runner.env.reward),
                    "episode": _checksum(runner.env.episode), "inputs": _checksum(runner.env.inputs),
                    "agent_pos": _f(runner.env.env_state.agent.pos)},
            "novelty": _checksum(runner.novelty), "key": np.asarray(runner.key).tolist()}


# ---------------------------------------------------------------------------------------------------- compare
def assert_matches(got, want, where: str = "") -> None:
    """Ints, bools and strings exactly; floats to RTOL (ATOL near zero); lists and dicts entry by entry."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), (where, sorted(got), sorted(want))
        for k in want:
            assert_matches(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), (where, got, want)
        for i, (g, w) in enumerate(zip(got, want)):
            assert_matches(g, w, f"{where}[{i}]")
    elif isinstance(want, float) or isinstance(got, float):
        assert isinstance(got, (int, float)), (where, got, want)
        if np.isnan(want):
            assert np.isnan(got), (where, got, want)
        else:
            assert abs(got - want) <= ATOL + RTOL * abs(want), f"{where}: {got!r} != golden {want!r}"
    else:
        assert got == want, f"{where}: {got!r} != golden {want!r}"


def _golden() -> dict:
    if not GOLDEN.exists():
        pytest.fail(f"{GOLDEN} is missing; make it with python tests/test_golden.py --regenerate")
    return json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module")
def golden():
    return _golden()


@pytest.mark.parametrize("task", list(TASKS))
def test_world_steps_of_every_task(golden, task):
    assert_matches(json.loads(json.dumps(world_numbers(task))), golden["world"][task], f"world.{task}")


def test_frame_confidence_map_and_rewards(golden):
    assert_matches(json.loads(json.dumps(frame_numbers())), golden["frame"], "frame")


def test_two_ppo_updates(golden, tmp_path):
    assert_matches(json.loads(json.dumps(trainer_numbers(str(tmp_path)))), golden["trainer"], "trainer")


def test_golden_covers_every_task(golden):
    assert sorted(golden["world"]) == sorted(TASKS)


def regenerate() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        numbers = {"world": {task: world_numbers(task) for task in TASKS}, "frame": frame_numbers(),
                   "trainer": trainer_numbers(tmp)}
    GOLDEN.write_text(json.dumps(numbers, indent=1) + "\n")
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--regenerate"]:
        raise SystemExit("usage: python tests/test_golden.py --regenerate")
    regenerate()
