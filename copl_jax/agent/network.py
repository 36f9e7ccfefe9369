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
        # Gumbel-max for both heads from one draw (what jax.random.categorical does per head): each random call
        # is a threefry hash of its own in the compiled program.
        m = self.move_logits.shape[-1]
        gumbel = jax.random.gumbel(key, (*self.move_logits.shape[:-1], m + self.act_logits.shape[-1]))
        return jnp.stack([(self.move_logits + gumbel[..., :m]).argmax(-1),
                          (self.act_logits + gumbel[..., m:]).argmax(-1)], axis=-1).astype(jnp.int32)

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
    """The network in three pieces, so a sequence can run its per-step parts batched over time (``unroll``):
    ``features`` (modality branches + fusion, any leading axes), the GRU (``gru``, one step in ``__call__``) and
    ``heads`` (actor + critic, any leading axes)."""

    config: AgentConfig

    def setup(self):
        c = self.config
        branch = (c.branch_width,) * 3
        self.voxel_embed = nn.Embed(NUM_BLOCKS, c.embed_width)
        self.compass = Mlp(branch)
        self.gps = Mlp(branch)
        self.voxels = Mlp(branch)
        self.biome = nn.Embed(NUM_BIOMES, c.embed_width)
        self.prev_action = nn.Embed(NUM_MOVE_ACTIONS * ACTION_DIMS[1], c.embed_width)
        if c.task_rep in ("copl", "lcrl_t", "lcrl_i"):
            self.task_rep = Mlp(branch)
        elif c.task_rep == "onehot":
            self.task_onehot = _dense(32)
        self.fusion = _dense(c.fusion_width)
        self.gru = nn.GRUCell(c.hidden_size)
        self.actor = Mlp((c.head_width,) * 3)
        self.actor_out = _dense(ACTION_DIMS[0] + ACTION_DIMS[1], 0.01)
        self.critic_task = _dense(32)
        self.critic = Mlp((c.head_width, c.head_width, 1), final_scale=1.0, final_activation=False)

    def features(self, x: AgentInput) -> chex.Array:
        """AgentInput [...] -> the fused input of the GRU, float[..., fusion_width]."""
        c = self.config
        voxels = self.voxel_embed(x.voxels)
        parts = [
            self.compass(x.compass),
            self.gps(x.gps),
            self.voxels(voxels.reshape(*voxels.shape[:-2], -1)),
            self.biome(x.biome),
            self.prev_action(x.prev_action[..., 0] * ACTION_DIMS[1] + x.prev_action[..., 1]),
            x.image_emb,
        ]
        if c.task_rep in ("copl", "lcrl_t", "lcrl_i"):
            parts.append(self.task_rep(x.task_rep))
        elif c.task_rep == "onehot":
            parts.append(nn.relu(self.task_onehot(jax.nn.one_hot(x.task_id, c.num_tasks))))
        return nn.relu(self.fusion(jnp.concatenate(parts, axis=-1)))

    def heads(self, out: chex.Array, task_id: chex.Array) -> tuple[MultiCategorical, chex.Array]:
        """GRU outputs float[..., H] -> (action distribution, value [...])."""
        logits = self.actor_out(self.actor(out))
        dist = MultiCategorical(logits[..., :ACTION_DIMS[0]], logits[..., ACTION_DIMS[0]:])
        task_feat = self.critic_task(jax.nn.one_hot(task_id, self.config.num_tasks))
        value = self.critic(jnp.concatenate([out, task_feat], axis=-1))[..., 0]
        return dist, value

    def __call__(self, hidden: chex.Array, x: AgentInput, start: chex.Array):
        """One step: (hidden [..., H], AgentInput [...], start bool[...]) -> (hidden, dist, value)."""
        fused = self.features(x)
        hidden = jnp.where(start[..., None], 0.0, hidden)
        hidden, out = self.gru(hidden, fused)
        dist, value = self.heads(out, x.task_id)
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

    Returns (final hidden, MultiCategorical [T, ...], values [T, ...]), the same as T calls of the network.

    Only the GRU's recurrence is sequential: the branches, the fusion layer, the GRU's input projections and the
    heads run once over all T steps (a PPO minibatch of [10, 96] chunks: 960-row matmuls instead of ten 96-row
    ones), and the recurrence does one [H, 3H] matmul a step instead of three."""
    fused = net.apply(params, inputs, method=ActorCritic.features)  # [T, ..., F]
    gru = params["params"]["gru"]
    dense = lambda x, name: x @ gru[name]["kernel"] + gru[name]["bias"]  # noqa: E731
    x_r, x_z, x_n = dense(fused, "ir"), dense(fused, "iz"), dense(fused, "in")
    h_kernel = jnp.concatenate([gru["hr"]["kernel"], gru["hz"]["kernel"], gru["hn"]["kernel"]], axis=-1)
    h_size = h_kernel.shape[0]

    def step(h, xs):  # flax's GRUCell: r, z gates; n = tanh(x_n + r * (h W_hn + b_hn)); h' = (1 - z) n + z h
        xr, xz, xn, start = xs
        h = jnp.where(start[..., None], 0.0, h)
        hh = h @ h_kernel
        r = jax.nn.sigmoid(xr + hh[..., :h_size])
        z = jax.nn.sigmoid(xz + hh[..., h_size:2 * h_size])
        n = jnp.tanh(xn + r * (hh[..., 2 * h_size:] + gru["hn"]["bias"]))
        h = (1.0 - z) * n + z * h
        return h, h

    hidden, outs = jax.lax.scan(step, hidden, (x_r, x_z, x_n, starts))
    dist, values = net.apply(params, outs, inputs.task_id, method=ActorCritic.heads)
    return hidden, dist, values
