"""The COPL / MineAgent actor-critic: per-modality MLP branches, a fusion layer, a GRU, an actor and a critic.

    net = ActorCritic(AgentConfig(task_rep="copl", task_rep_dim=160, num_tasks=4))
    params = init_agent(key, net, image_dim=64)
    hidden, dist, value = net.apply(params, hidden, agent_input, start)        # one step, any batch shape
    hidden, dist, value = unroll(net, params, hidden0, inputs[T], starts[T])   # a sequence (truncated BPTT)

``start`` marks the first step of an episode: the GRU state is zeroed *before* that step, so a state carried across
an auto-reset never leaks into the next episode (purejaxrl's ``ppo_rnn`` convention).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from copl_jax.world.blocks import NUM_BIOMES, NUM_BLOCKS
from copl_jax.world.physics import ACTION_DIMS

TASK_REPS = ("copl", "lcrl_t", "lcrl_i", "onehot", "none")
NUM_MOVE_ACTIONS = ACTION_DIMS[0]


@struct.dataclass
class AgentInput:
    """What the policy sees at one step (leading batch/time axes allowed on every field)."""

    compass: chex.Array  # float32[4]: sin, cos of yaw and pitch
    gps: chex.Array  # float32[3]: position over the world size
    voxels: chex.Array  # int32[27]: block ids around the feet
    biome: chex.Array  # int32[]
    prev_action: chex.Array  # int32[2]
    task_id: chex.Array  # int32[]: for the critic's task one-hot (and the one-hot baseline)
    image_emb: chex.Array  # float32[D]: the frozen grounding model's image embedding
    task_rep: chex.Array  # float32[R]: the flattened confidence map (copl), a text embedding (lcrl_*), or unused


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    task_rep: str = "copl"  # one of TASK_REPS
    task_rep_dim: int = 160  # R: Hp * Wp for copl, D for lcrl_*; ignored by onehot and none
    num_tasks: int = 1  # size of the task one-hot (critic, and the onehot task representation)
    branch_width: int = 128
    fusion_width: int = 512
    hidden_size: int = 256  # GRU state
    head_width: int = 256
    embed_width: int = 8  # block, biome and previous-action embeddings

    def __post_init__(self):
        if self.task_rep not in TASK_REPS:
            raise ValueError(f"unknown task representation {self.task_rep!r}; accepted: {', '.join(TASK_REPS)}")
        if self.num_tasks < 1:
            raise ValueError(f"num_tasks={self.num_tasks}; accepted: >= 1")


def _dense(width: int, scale: float = float(np.sqrt(2)), name: str | None = None) -> nn.Dense:
    return nn.Dense(width, kernel_init=nn.initializers.orthogonal(scale), bias_init=nn.initializers.zeros, name=name)


class Mlp(nn.Module):
    widths: Sequence[int]
    final_scale: float = float(np.sqrt(2))
    final_activation: bool = True

    @nn.compact
    def __call__(self, x):
        for i, w in enumerate(self.widths):
            last = i == len(self.widths) - 1
            x = _dense(w, self.final_scale if last else float(np.sqrt(2)))(x)
            if not last or self.final_activation:
                x = nn.relu(x)
        return x


@struct.dataclass
class MultiCategorical:
    """Two independent categoricals (movement 12, interaction 3); log-probs and entropies are summed."""

    move_logits: chex.Array  # float[..., 12]
    act_logits: chex.Array  # float[..., 3]

    def sample(self, key: chex.PRNGKey) -> chex.Array:
        k1, k2 = jax.random.split(key)
        return jnp.stack([jax.random.categorical(k1, self.move_logits),
                          jax.random.categorical(k2, self.act_logits)], axis=-1).astype(jnp.int32)

    def mode(self) -> chex.Array:
        return jnp.stack([self.move_logits.argmax(-1), self.act_logits.argmax(-1)], axis=-1).astype(jnp.int32)

    def log_prob(self, action: chex.Array) -> chex.Array:
        lm = jax.nn.log_softmax(self.move_logits)
        la = jax.nn.log_softmax(self.act_logits)
        return (jnp.take_along_axis(lm, action[..., :1], -1)[..., 0]
                + jnp.take_along_axis(la, action[..., 1:], -1)[..., 0])

    def entropy(self) -> chex.Array:
        def h(logits):
            logp = jax.nn.log_softmax(logits)
            return -(jnp.exp(logp) * logp).sum(-1)
        return h(self.move_logits) + h(self.act_logits)


class ActorCritic(nn.Module):
    config: AgentConfig

    @nn.compact
    def __call__(self, hidden: chex.Array, x: AgentInput, start: chex.Array):
        c = self.config
        w = c.branch_width
        branch = (w, w, w)
        voxels = nn.Embed(NUM_BLOCKS, c.embed_width, name="voxel_embed")(x.voxels)
        parts = [
            Mlp(branch, name="compass")(x.compass),
            Mlp(branch, name="gps")(x.gps),
            Mlp(branch, name="voxels")(voxels.reshape(*voxels.shape[:-2], -1)),
            nn.Embed(NUM_BIOMES, c.embed_width, name="biome")(x.biome),
            nn.Embed(NUM_MOVE_ACTIONS * ACTION_DIMS[1], c.embed_width, name="prev_action")(
                x.prev_action[..., 0] * ACTION_DIMS[1] + x.prev_action[..., 1]),
            x.image_emb,
        ]
        task_onehot = jax.nn.one_hot(x.task_id, c.num_tasks)
        if c.task_rep in ("copl", "lcrl_t", "lcrl_i"):
            parts.append(Mlp(branch, name="task_rep")(x.task_rep))
        elif c.task_rep == "onehot":
            parts.append(nn.relu(_dense(32)(task_onehot)))
        fused = nn.relu(_dense(c.fusion_width, name="fusion")(jnp.concatenate(parts, axis=-1)))

        hidden = jnp.where(start[..., None], 0.0, hidden)
        hidden, out = nn.GRUCell(c.hidden_size, name="gru")(hidden, fused)

        trunk = Mlp((c.head_width,) * 3, name="actor")(out)
        logits = _dense(ACTION_DIMS[0] + ACTION_DIMS[1], 0.01, name="actor_out")(trunk)
        dist = MultiCategorical(logits[..., :ACTION_DIMS[0]], logits[..., ACTION_DIMS[0]:])
        task_feat = _dense(32, name="critic_task")(task_onehot)
        value = Mlp((c.head_width, c.head_width, 1), final_scale=1.0, final_activation=False, name="critic")(
            jnp.concatenate([out, task_feat], axis=-1))[..., 0]
        return hidden, dist, value


def dummy_input(config: AgentConfig, image_dim: int, batch: tuple[int, ...] = ()) -> AgentInput:
    z = lambda *s, dt=jnp.float32: jnp.zeros(batch + s, dt)  # noqa: E731
    return AgentInput(compass=z(4), gps=z(3), voxels=z(27, dt=jnp.int32), biome=z(dt=jnp.int32),
                      prev_action=z(2, dt=jnp.int32), task_id=z(dt=jnp.int32), image_emb=z(image_dim),
                      task_rep=z(max(config.task_rep_dim, 1)))


def init_agent(key: chex.PRNGKey, net: ActorCritic, image_dim: int):
    x = dummy_input(net.config, image_dim, (1,))
    return net.init(key, jnp.zeros((1, net.config.hidden_size)), x, jnp.zeros((1,), bool))


def unroll(net: ActorCritic, params, hidden: chex.Array, inputs: AgentInput, starts: chex.Array):
    """Run a sequence: inputs and starts with a leading time axis [T, ...]; hidden [..., H] before step 0.

    Returns (final hidden, MultiCategorical [T, ...], values [T, ...])."""

    def step(h, xs):
        x, s = xs
        h, dist, value = net.apply(params, h, x, s)
        return h, (dist, value)

    hidden, (dist, values) = jax.lax.scan(step, hidden, (inputs, starts))
    return hidden, dist, values
