"""Look at the world: an expert episode as a GIF, one frame as a PNG, or a gallery of animals or biomes.

    python -m copl_jax.world.show task=hunt_cow out=hunt_cow.gif
    python -m copl_jax.world.show task=hunt_cow out=frame.png frame=10
    python -m copl_jax.world.show gallery=animals out=docs/images/animals.png
    python -m copl_jax.world.show gallery=biomes out=docs/images/biomes.png

Each picture is the RGB frame with the ground-truth segmentation beside it, in colour. ``--help`` lists the keys.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from PIL import Image

from copl_jax import cli
from copl_jax.world import TASKS, expert, make
from copl_jax.world.blocks import BIOME, BIOME_NAMES
from copl_jax.world.classes import NUM_CLASSES
from copl_jax.world.mob_types import MOB_NAMES
from copl_jax.world.render import render

GALLERIES = ("animals", "biomes")
COMMAND = cli.Command(
    "python -m copl_jax.world.show", __doc__.splitlines()[0],
    cli.Key("task", cli.Choice(*sorted(TASKS)), "hunt_cow", "the task set of the expert episode"),
    cli.Key("out", cli.Path(suffixes=(".gif", ".png")), "hunt_cow.gif",
            ".gif: the whole episode; .png: one frame, or the gallery"),
    cli.Key("seed", cli.Int(ge=0), 0, "the episode's random key"),
    cli.Key("frame", cli.Int(ge=0), 0, "which step of the episode a .png shows (the last if past the end)"),
    cli.Key("scale", cli.Int(ge=1), 3, "pixel upscaling"),
    cli.Key("gallery", cli.Optional(cli.Choice(*GALLERIES)), None, "one frame per animal or per biome instead"),
    cli.Key("height", cli.Optional(cli.Int(ge=1)), None, "frame height in pixels; null: make()'s default"),
    cli.Key("width", cli.Optional(cli.Int(ge=1)), None, "frame width in pixels; null: make()'s default"),
    cli.Key("progress", cli.Bool(), True, "a progress bar over a gallery's pictures"),
    examples=("python -m copl_jax.world.show task=hunt_cow out=frame.png frame=10",
              "python -m copl_jax.world.show gallery=animals out=animals.png"),
)


def segmentation_palette() -> np.ndarray:
    """A fixed, well-spread colour per class id (sky black)."""
    rng = np.random.default_rng(7)
    palette = rng.integers(40, 256, (NUM_CLASSES, 3)).astype(np.uint8)
    palette[0] = 0
    return palette


def side_by_side(rgb: np.ndarray, seg: np.ndarray, scale: int) -> Image.Image:
    """The frame and its coloured segmentation next to each other, upscaled by ``scale``."""
    coloured = segmentation_palette()[seg]
    gap = np.full((rgb.shape[0], 2, 3), 255, np.uint8)
    both = np.concatenate([rgb, gap, coloured], axis=1)
    img = Image.fromarray(both)
    return img.resize((img.width * scale, img.height * scale), Image.NEAREST)


def expert_frames(task: str, seed: int, overrides: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """Frames (rgb, seg) of one expert episode of ``task``, up to and including its last step."""
    env, params = make(task, **overrides)
    steps = int(params.tasks.max_steps.max())

    def run(key):
        _, state = env.reset(key, params)

        def body(carry, k):
            state, done = carry
            k_act, k_step = jax.random.split(k)
            rgb, seg = render(state, params)
            _, state, _, terminated, truncated, _ = env.step(k_step, state, expert.act(k_act, state, params), params)
            return (state, done | terminated | truncated), (rgb, seg, done)

        _, frames = jax.lax.scan(body, (state, jnp.bool_(False)), jax.random.split(key, steps))
        return frames

    rgb, seg, done = map(np.asarray, jax.jit(run)(jax.random.PRNGKey(seed)))
    keep = ~done
    return list(zip(rgb[keep], seg[keep]))


def gallery(kind: str, overrides: dict, progress: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """One frame per animal (standing 3.5 blocks ahead on plains) or per biome (a look from a start column)."""
    from tqdm import tqdm

    frames = []
    if kind == "animals":
        env, params = make("hunt_cow", pool_size=1, **overrides)
        state = env.reset_state(jax.random.PRNGKey(0), params)
        ahead = state.agent.pos + 3.5 * jnp.array([-jnp.sin(jnp.deg2rad(state.agent.yaw)), 0.0,
                                                    jnp.cos(jnp.deg2rad(state.agent.yaw))])
        for kind_id in tqdm(range(len(MOB_NAMES)), desc="animals", disable=not progress):
            mobs = state.mobs
            alive = jnp.arange(mobs.kind.shape[0]) == 0
            pos = mobs.pos.at[0].set(ahead.at[1].set(state.agent.pos[1]))
            one = state.replace(mobs=mobs.replace(kind=mobs.kind.at[0].set(kind_id), pos=pos, alive=alive,
                                                  heading=mobs.heading.at[0].set(state.agent.yaw + 120.0)))
            rgb, seg = render(one, params)
            frames.append((np.asarray(rgb), np.asarray(seg)))
    else:
        for biome in tqdm(BIOME_NAMES, desc="biomes", disable=not progress):
            task = {"plains": "hunt_cow", "forest": "chop_tree", "flower_forest": "harvest", "river": "harvest_unseen"}
            env, params = make(task[biome], pool_size=1, **overrides)
            for i in range(64):
                state = env.reset_state(jax.random.PRNGKey(i), params)
                if int(state.biome) == BIOME[biome]:
                    break
            rgb, seg = render(state.replace(agent=state.agent.replace(pitch=jnp.float32(15.0))), params)
            frames.append((np.asarray(rgb), np.asarray(seg)))
    return frames


def main(argv: list[str] | None = None) -> None:
    args = COMMAND.parse(argv)
    out, scale = args.out, args.scale
    overrides = {"render": True}
    if args.height is not None:
        overrides["image_height"] = args.height
    if args.width is not None:
        overrides["image_width"] = args.width

    with cli.user_errors():
        if args.gallery:
            tiles = [side_by_side(rgb, seg, scale) for rgb, seg in gallery(args.gallery, overrides, args.progress)]
            columns = 2
            rows = (len(tiles) + columns - 1) // columns
            sheet = Image.new("RGB", (columns * tiles[0].width + 4 * (columns - 1),
                                      rows * tiles[0].height + 4 * (rows - 1)), "white")
            for i, tile in enumerate(tiles):
                sheet.paste(tile, ((i % columns) * (tile.width + 4), (i // columns) * (tile.height + 4)))
            sheet.save(out)
            print(f"wrote {out}: {args.gallery} gallery, {len(tiles)} pictures")
            return
        print(f"compiling and running an expert episode of {args.task} ...", flush=True)
        frames = expert_frames(args.task, args.seed, overrides)
        if out.endswith(".png"):
            index = min(args.frame, len(frames) - 1)
            side_by_side(*frames[index], scale).save(out)
            print(f"wrote {out}: frame {index} of {len(frames)} of an expert episode of {args.task}")
        else:
            images = [side_by_side(rgb, seg, scale) for rgb, seg in frames]
            images[0].save(out, save_all=True, append_images=images[1:], duration=50, loop=0)
            print(f"wrote {out}: {len(images)} frames of an expert episode of {args.task}")


if __name__ == "__main__":
    main()
