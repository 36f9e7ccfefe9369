"""A GIF of a trained agent: the frame it sees, beside the confidence map of its target and the reward's map.

    python -m copl_jax.show_agent run=runs/hunt_cow-copl-focal [env=hunt_cow] [seed=0] [instruction=0] [out=...]
    python -m copl_jax.show_agent --help          # every key with its type and default
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from copl_jax import cli
from copl_jax.world.env import single_instruction
from copl_jax.world.tasks import TASKS

COMMAND = cli.Command(
    "python -m copl_jax.show_agent", __doc__.splitlines()[0],
    cli.Key("run", cli.Path(exists="any", what="made by python -m copl_jax.train, or a policy .npz"),
            help="the trained run: its directory or an exported policy file"),
    cli.Key("env", cli.Optional(cli.Choice(*sorted(TASKS))), None, "the task set to play; null: the run's own"),
    cli.Key("instruction", cli.Int(ge=0), 0, "index of the instruction in the task set"),
    cli.Key("seed", cli.Int(ge=0), 0, "which of the run's trained seeds (0: the first)"),
    cli.Key("episode_seed", cli.Int(ge=0), 0, "the episode's random key"),
    cli.Key("greedy", cli.Bool(), False, "the most likely action instead of a sample"),
    cli.Key("scale", cli.Int(ge=1), 4, "pixel upscaling of the frames"),
    cli.Key("out", cli.Optional(cli.Path(suffixes=(".gif",))), None,
            "the GIF; null: RUN/agent_ENV_I.gif (ENV: 'trained' when env= is not given, I: instruction=)"),
    examples=("python -m copl_jax.show_agent run=runs/hunt_cow-copl-focal env=hunt_sheep greedy=true",),
)


def heat(m: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """A [Hp, Wp] map in [0, 1] as an RGB image of size ``hw`` (black -> yellow)."""
    m = np.clip(m, 0.0, 1.0)
    rgb = np.stack([m, m ** 0.5 * 0.9, m * 0.1], -1)
    img = Image.fromarray((rgb * 255).astype(np.uint8)).resize((hw[1], hw[0]), Image.NEAREST)
    return np.asarray(img)


def agent_episode(run: str, env: str, instruction: int, seed_index: int, episode_seed: int, greedy: bool):
    """(rgb [T, H, W, 3], raw maps [T, Hp, Wp], reward maps, instruction text, success) of one episode."""
    from copl_jax.evaluate import check_transfer, playing_config
    from copl_jax.policy import load_agent
    from copl_jax.train.program import Trainer
    from copl_jax.train.rollout import ground, make_grounder

    cfg, params, _ = load_agent(run)
    env = env or cfg.env
    check_transfer(cfg.method, cfg.env, env)
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"seed={seed_index}; accepted: 0 to {cfg.seeds - 1} (the run trained {cfg.seeds} seed(s))")
    if not 0 <= instruction < len(TASKS[env]):
        raise ValueError(f"instruction={instruction}; accepted: 0..{len(TASKS[env]) - 1} for env={env}")
    trainer = Trainer(playing_config(cfg, env, 1), agent_num_tasks=len(TASKS[cfg.env]))
    ins = trainer.env.instructions[instruction]
    grounder = make_grounder(trainer.grounder.params, (ins,), trainer.grid, cfg.kernel_sigma,
                             oracle=cfg.grounding == "oracle")
    stepper = trainer.make_stepper(single_instruction(trainer.env_params, instruction), grounder)
    stepper.greedy = greedy
    seed_params = jax.tree.map(lambda x: jnp.asarray(x[seed_index]), params)

    def run_episode(key):
        k_reset, k_run = jax.random.split(key)
        carry = stepper.reset(k_reset, 1, stagger=False)

        def body(state, k):
            carry, finished = state
            rgb, seg = stepper.frames(carry.env_state)
            view = ground(grounder, rgb, seg, carry.env_state.task_id)
            carry, _, stats, _, _ = stepper.step(seed_params, carry, k, None)
            return (carry, finished | stats.done), (rgb[0], view.raw_map[0], view.reward_map[0], finished[0],
                                                   stats.success[0])

        _, out = jax.lax.scan(body, (carry, jnp.zeros(1, bool)), jax.random.split(k_run, int(ins.max_steps)))
        return out

    rgb, raw, reward_map, finished, success = map(np.asarray, jax.jit(run_episode)(jax.random.PRNGKey(episode_seed)))
    keep = ~finished
    return rgb[keep], raw[keep], reward_map[keep], ins.text, bool(success[keep].any())


CAPTION_PAD = 3          # pixels of white above and below the caption's line


@functools.cache
def caption_font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu Sans at ``size`` pixels, the TrueType font matplotlib ships (a dependency: nothing is downloaded).

    PIL's built-in bitmap font, the fallback should the file be missing, draws a space about a pixel wide."""
    try:
        import matplotlib

        return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)
    except (ImportError, OSError):
        try:
            return ImageFont.load_default(size)      # scalable in Pillow >= 10.1 (with FreeType)
        except TypeError:
            return ImageFont.load_default()


def fitted_size(text: str, width: int, size: int, smallest: int = 8) -> int | None:
    """The largest font size from ``size`` down to ``smallest`` at which ``text`` fits ``width`` pixels; None: none."""
    draw = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    for s in range(size, smallest - 1, -1):
        if draw.textlength(text, font=caption_font(s)) <= width - 4:
            return s
    return None


def caption_bar(text: str, width: int, size: int) -> Image.Image:
    """A white strip ``width`` pixels wide, ``text`` in black on it at ``size`` pixels (its height: the font's line)."""
    font = caption_font(size)
    ascent, descent = font.getmetrics() if hasattr(font, "getmetrics") else (size, 0)
    bar = Image.new("RGB", (width, ascent + descent + 2 * CAPTION_PAD), "white")
    ImageDraw.Draw(bar).text((2, CAPTION_PAD), text, fill="black", font=font)
    return bar


def compose(rgb, raw, reward_map, text: str, step: int, scale: int) -> Image.Image:
    h, w = rgb.shape[0] * scale, rgb.shape[1] * scale
    frame = np.asarray(Image.fromarray(rgb).resize((w, h), Image.NEAREST))
    gap = np.full((h, 4, 3), 255, np.uint8)
    row = np.concatenate([frame, gap, heat(raw, (h, w)), gap, heat(reward_map, (h, w))], axis=1)
    # 14 px at the default scale=4 (panels 160 px high), smaller to fit the width at small scales; the size is
    # chosen for a 4-digit step so that every frame of a GIF has the same one, and the panels' legend is left out
    # when even 8 px is too wide
    size, legend = min(14, 8 + 3 * scale // 2), " | frame, confidence map, reward map"
    fit = fitted_size(f"{text} | step 0000{legend}", row.shape[1], size)
    if fit is None:
        legend, fit = "", fitted_size(f"{text} | step 0000", row.shape[1], size) or 8
    bar = caption_bar(f"{text} | step {step}{legend}", row.shape[1], fit)
    canvas = Image.new("RGB", (row.shape[1], bar.height + h), "white")
    canvas.paste(bar, (0, 0))
    canvas.paste(Image.fromarray(row), (0, bar.height))
    return canvas


def main(argv: list[str] | None = None) -> None:
    args = COMMAND.parse(argv)
    print(f"loading {args.run}, compiling and playing one episode ...", flush=True)
    with cli.user_errors():
        rgb, raw, reward_map, text, success = agent_episode(args.run, args.env or "", args.instruction, args.seed,
                                                            args.episode_seed, args.greedy)
        env = args.env or "trained"
        run = Path(args.run)
        out = args.out or str(run.parent / f"{run.stem}_agent_{env}_{args.instruction}.gif" if run.is_file()
                              else run / f"agent_{env}_{args.instruction}.gif")
        images = [compose(rgb[t], raw[t], reward_map[t], text, t, args.scale) for t in range(len(rgb))]
        images[0].save(out, save_all=True, append_images=images[1:], duration=80, loop=0)
    print(f"wrote {out}: {len(images)} frames of '{text}' ({'success' if success else 'no success'})")


if __name__ == "__main__":
    main()
