"""The trainer on a tiny configuration (8 x 12 frames, a one-block ViT, 4 envs, 10-step rollouts): the config
layer's errors, determinism, a killed run resuming to the same metrics, NaN stops, and the rollout's rewards."""

import csv
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.grounding.clip import GroundingConfig, init_grounding
from copl_jax.grounding.vit import ViTConfig
from copl_jax.train import Trainer, run_config
from copl_jax.train.config import RunConfig
from copl_jax.train.rollout import clip_prompts
from copl_jax.train.run import RunStopped, train
from copl_jax.world.tasks import TASKS

TINY_GROUNDING = GroundingConfig(image=ViTConfig(image_hw=(8, 12), patch=4, width=16, depth=1, heads=2, embed_dim=64))
TINY_OVERRIDES = ["env=hunt_cow", "num_envs=4", "ppo.num_steps=10", "ppo.minibatches=2", "ppo.epochs=2",
                  "updates_per_chunk=1", "world.world_size=40", "world.pool_size=2", "world.image_height=8",
                  "world.image_width=12", "progress=false"]


def tiny_config(tmp_path, *extra) -> RunConfig:
    return run_config(TINY_OVERRIDES + [f"out_dir={tmp_path}", *extra])


def tiny_grounding_params():
    return init_grounding(jax.random.PRNGKey(0), TINY_GROUNDING)


def make_tiny_trainer(out_dir) -> Trainer:
    """The tiny trainer, both programs compiled at once ahead of time as train() does. test_sharding builds this
    one too, so whichever worker compiles it first fills the shared cache for the other."""
    trainer = Trainer(tiny_config(out_dir, "total_steps=120"), grounding_params=tiny_grounding_params())
    trainer.compile()
    return trainer


@pytest.fixture(scope="module")
def tiny_trainer(tmp_path_factory):
    return make_tiny_trainer(tmp_path_factory.mktemp("run"))


@pytest.fixture(scope="module")
def tiny_run(tiny_trainer, tmp_path_factory):
    """A finished two-update run of the tiny trainer on saved tiny grounding weights, for the tools' tests."""
    from copl_jax.grounding.pretrained import save_pretrained

    root = tmp_path_factory.mktemp("tools")
    save_pretrained(tiny_trainer.grounder.params, root / "grounding", {"note": "tiny random weights for tests"})
    cfg = dataclasses.replace(tiny_trainer.cfg, out_dir=str(root / "run"), total_steps=80,
                              grounding_path=str(root / "grounding"))
    train(cfg, trainer=tiny_trainer)
    return root / "run"


# The evaluation tests' episodes and envs: more episodes than envs, so the episodes queue
EVAL_EPISODES, EVAL_SLOTS = 5, 3


@pytest.fixture(scope="module")
def tiny_run_evaluated(tiny_run):
    from copl_jax.evaluate import evaluate

    return evaluate(str(tiny_run), episodes=EVAL_EPISODES, envs=EVAL_SLOTS)


def read_metrics(path):
    with open(path / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------------------------------- config
def test_config_groups_compose_into_a_run_config():
    cfg = run_config(["env=hunting", "method=lcrl_t", "reward=focal_delta", "ppo=paper", "seeds=2"])
    assert (cfg.env, cfg.method, cfg.reward, cfg.seeds) == ("hunting", "lcrl_t", "focal_delta", 2)
    assert cfg.ppo.num_envs == 4 and cfg.ppo.num_steps == 1000 and cfg.total_steps == 2_000_000
    assert run_config(["env=hunt_cow"]).total_steps == 1_000_000
    assert run_config(["env=hunt_cow", "num_envs=8"]).ppo.num_envs == 8


@pytest.mark.parametrize("overrides, message", [
    (["env=hunt_dragon"], "hunt_cow"),  # Hydra lists the accepted group values
    (["method=clip"], "copl"),
    (["reward=dense"], "focal"),
    (["no_such_key=1"], "no_such_key"),
])
def test_bad_group_values_and_keys_are_refused(overrides, message):
    from hydra.errors import HydraException

    with pytest.raises((HydraException, ValueError), match=message):
        run_config(overrides)


def test_impossible_combinations_are_refused():
    with pytest.raises(ValueError, match="method=single needs a single-task env"):
        run_config(["env=hunting", "method=single"])
    with pytest.raises(ValueError, match="seeds=0"):
        run_config(["seeds=0"])
    with pytest.raises(ValueError, match="multiple of chunk_length"):
        run_config(["ppo.num_steps=15"])


def test_mineclip_prompts_put_the_task_first_and_never_repeat_it():
    from copl_jax.grounding.captions import MINECLIP_NEGATIVES
    from copl_jax.grounding.targets import extract_target

    ins = TASKS["hunt_cow"][0]
    prompts = clip_prompts(ins)
    assert prompts[0] == "hunt a cow on plains with a diamond sword"
    assert len(prompts) == 32 and len(set(prompts)) == 32
    # one fixed list for every single task, as the COPL authors' MineDojo negatives: none names a single task's target
    singles = ("hunt_cow", "hunt_sheep", "hunt_pig", "hunt_chicken", "milk_cow", "shear_sheep", "chop_tree")
    assert all(clip_prompts(TASKS[t][0])[1:] == list(MINECLIP_NEGATIVES[:31]) for t in singles)
    # a task whose target a negative names drops it for a spare: hunt a horse
    horse = next(i for i in TASKS["hunting_unseen"] if i.text == "hunt a horse")
    negatives = clip_prompts(horse)[1:]
    assert "hunt a horse on plains with a diamond sword" not in negatives and len(set(negatives)) == 31
    assert MINECLIP_NEGATIVES[31] in negatives

    def leads_to(prompt):
        try:
            return extract_target(prompt)
        except ValueError:
            return ""

    for name in TASKS:  # every instruction of the world gets 31 negatives, none leading to its own target
        for i in TASKS[name]:
            p = clip_prompts(i)
            assert len(set(p)) == 32 and extract_target(i.text) not in {leads_to(q) for q in p[1:]}


# ---------------------------------------------------------------------------------------------------- program
def test_same_seed_gives_identical_metrics(tiny_trainer):
    a, ma = tiny_trainer.chunk(tiny_trainer.init_seeds())
    b, mb = tiny_trainer.chunk(tiny_trainer.init_seeds())
    for k in ma:
        np.testing.assert_array_equal(np.asarray(ma[k]), np.asarray(mb[k]), err_msg=k)
    assert np.isfinite(np.asarray(ma["loss"])).all()


def test_two_seeds_train_side_by_side_in_one_program(tiny_trainer, tmp_path):
    trainer = Trainer(tiny_config(tmp_path, "seeds=2"), grounding_params=tiny_trainer.grounder.params)
    # the init once hung here on 2 cores (a vmapped orthogonal init is a batched QR; see Trainer.__init__)
    runner, metrics = trainer.chunk(trainer.init_seeds())
    loss = np.asarray(metrics["loss"])
    assert loss.shape == (2, 1) and np.isfinite(loss).all() and loss[0, 0] != loss[1, 0]
    _, single = tiny_trainer.chunk(tiny_trainer.init_seeds())  # seed 0 alone: the same keys, so the same update
    for k in ("return_mean", "value_target_mean", "episodes"):
        np.testing.assert_allclose(np.asarray(metrics[k])[0], np.asarray(single[k])[0], rtol=1e-4, err_msg=k)


def test_rollout_rewards_and_shapes(tiny_trainer):
    runner = tiny_trainer.init_seeds()
    one = jax.tree.map(lambda x: x[0], runner)
    _, traj, stats, views = jax.jit(tiny_trainer.rollout)(one)
    t, b = 10, 4
    assert traj.reward.shape == (t, b) and traj.inputs.task_rep.shape == (t, b, 6)  # 2 x 3 map, flattened
    assert views.reward_map.shape == (t, b, 2, 3)
    assert set(np.unique(np.asarray(views.reward_map))) <= {0.0, 1.0}
    # no success in 10 random steps is possible only via env reward 100; intrinsic = focal in [0, 1] times 5
    intrinsic = np.asarray(stats.intrinsic)
    assert (intrinsic >= 0).all() and (intrinsic <= 1).all()
    # the first stored step of every env is an episode start (the GRU starts from zero)
    assert np.asarray(traj.start[0]).all()


def test_killed_run_resumes_to_the_same_metrics(tiny_trainer, tmp_path, caplog):
    base = dataclasses.replace(tiny_trainer.cfg, total_steps=120)  # 3 updates of 40 steps
    straight = train(dataclasses.replace(base, out_dir=str(tmp_path / "straight")), trainer=tiny_trainer)
    interrupted = dataclasses.replace(base, out_dir=str(tmp_path / "interrupted"))
    train(interrupted, max_chunks=1, trainer=tiny_trainer)  # "killed" after the first chunk's checkpoint
    assert len(read_metrics(tmp_path / "interrupted")) == 1
    with caplog.at_level("INFO", logger="copl_jax.train.run"):
        train(interrupted, trainer=tiny_trainer)
    assert f"resuming {tmp_path / 'interrupted'} from update 1 of 3" in caplog.text
    rows_a, rows_b = read_metrics(straight), read_metrics(tmp_path / "interrupted")
    assert [r["update"] for r in rows_b] == ["1", "2", "3"]
    for ra, rb in zip(rows_a, rows_b):
        for k in ra:
            if k != "time_s":
                assert ra[k] == rb[k], (k, ra[k], rb[k])


def test_resume_with_other_settings_is_refused(tiny_trainer, tmp_path):
    cfg = dataclasses.replace(tiny_trainer.cfg, out_dir=str(tmp_path), total_steps=40)
    train(cfg, trainer=tiny_trainer)
    with pytest.raises(ValueError, match="focal_coef"):
        train(dataclasses.replace(cfg, focal_coef=50.0), trainer=tiny_trainer)


def test_nan_stops_the_run_and_keeps_the_checkpoint(tiny_trainer, tmp_path):
    cfg = dataclasses.replace(tiny_trainer.cfg, out_dir=str(tmp_path), total_steps=80)
    train(cfg, max_chunks=1, trainer=tiny_trainer)

    class Poisoned:  # the same trainer whose next chunk returns NaN losses
        def __getattr__(self, name):
            return getattr(tiny_trainer, name)

        def chunk(self, runner):
            runner, metrics = tiny_trainer.chunk(runner)
            return runner, dict(metrics, loss=jnp.full_like(metrics["loss"], jnp.nan))

    with pytest.raises(RunStopped, match="update 2"):
        train(cfg, trainer=Poisoned())
    assert [r["update"] for r in read_metrics(tmp_path)] == ["1"]
    from copl_jax.train.run import checkpoint_manager

    assert checkpoint_manager(tmp_path).latest_step() == 1


def test_a_checkpoint_of_another_state_layout_is_refused_by_name(tmp_path):
    """A checkpoint whose tree differs from the trainer's (e.g. the per-leaf Adam state of older runs) gives an
    error naming the checkpoint and the way out, not orbax's bare structure error."""
    import orbax.checkpoint as ocp

    from copl_jax.train.run import checkpoint_manager, restore_runner

    manager = checkpoint_manager(tmp_path)
    manager.save(3, args=ocp.args.StandardSave({"params": jnp.ones(3), "opt": {"mu": jnp.ones(3), "nu": jnp.ones(3)}}))
    manager.wait_until_finished()
    with pytest.raises(ValueError, match=r"checkpoint 3 in .* does not fit .*load_run.*new out_dir"):
        restore_runner(manager, {"params": jnp.ones(3), "opt": jnp.ones(6)})
    restored = restore_runner(manager, {"params": jnp.ones(3), "opt": {"mu": jnp.ones(3), "nu": jnp.ones(3)}})
    np.testing.assert_array_equal(restored["opt"]["nu"], np.ones(3))


# ---------------------------------------------------------------------------------------------------- tools
def test_evaluate_plot_and_transfer_checks(tiny_run, tiny_run_evaluated, tmp_path):
    from copl_jax.evaluate import check_transfer, summary_markdown
    from copl_jax.plot import load_curves, plot

    steps, mean, se, seeds = load_curves(tiny_run, "success_rate", smooth=1)
    assert list(steps) == [40, 80] and seeds == 1 and (se == 0).all()
    plot([str(tiny_run)], ["success_rate", "return_mean"], str(tmp_path / "c.png"), smooth=2)
    assert (tmp_path / "c.png").stat().st_size > 0
    with pytest.raises(ValueError, match="unknown metric 'nope'"):
        load_curves(tiny_run, "nope", 1)

    rows, run_cfg, update = tiny_run_evaluated
    assert update == 2 and len(rows) == 1 and rows[0]["episodes"] == EVAL_EPISODES
    assert 0.0 <= rows[0]["success"] <= 1.0 and 1 <= rows[0]["mean_length"] <= 200
    assert "hunt a cow" in summary_markdown(rows, run_cfg, "hunt_cow", update, "cmd")

    check_transfer("copl", "hunting", "hunting_unseen")  # a grounded agent may go anywhere
    with pytest.raises(ValueError, match="method=onehot cannot be evaluated on env=hunting_unseen"):
        check_transfer("onehot", "hunting", "hunting_unseen")
    with pytest.raises(ValueError, match="unknown env 'nowhere'"):
        check_transfer("copl", "hunting", "nowhere")


def test_evaluation_queues_episodes_through_its_envs_and_records_the_first_started(tiny_run, tiny_run_evaluated):
    """Five episodes through three envs: each env starts the next episode as its own ends; the recorded ones are the
    first five started (ids in slot order), each once, and the loop stops when the last of them ends. The
    bookkeeping is replayed in NumPy on a plain scan of the same steps, stepped with the run's own focal reward.
    The program is evaluate()'s for the tiny run (after ``tiny_run_evaluated``, a compile-cache hit), asked for
    with reward=ndclip: evaluation plays without the intrinsic reward (ND_CLIP's would need the run's novelty
    predictor, which a policy file does not keep), and the episodes must not change for it."""
    from copl_jax.evaluate import evaluation_program
    from copl_jax.policy import load_agent
    from copl_jax.train.rollout import make_grounder
    from copl_jax.world.env import single_instruction

    cfg, run_params, _ = load_agent(str(tiny_run))
    trainer, program = evaluation_program(dataclasses.replace(cfg, reward="ndclip"), cfg.env, EVAL_EPISODES,
                                          envs=EVAL_SLOTS)
    assert cfg.reward == "focal" and trainer.cfg.reward == "sparse"
    own = Trainer(dataclasses.replace(trainer.cfg, reward="focal"), agent_num_tasks=len(TASKS[cfg.env]))
    slots, episodes, limit = EVAL_SLOTS, EVAL_EPISODES, 12
    assert trainer.cfg.ppo.num_envs == slots
    params = jax.tree.map(lambda x: jnp.asarray(np.asarray(x[0])), run_params)  # as evaluate() passes them
    grounder = make_grounder(trainer.grounder.params, (trainer.env.instructions[0],), trainer.grid, cfg.kernel_sigma,
                             oracle=False)
    env_params = single_instruction(trainer.env_params, 0)
    env_params = env_params.replace(tasks=env_params.tasks.replace(
        max_steps=jnp.full_like(env_params.tasks.max_steps, limit)))
    key = jax.random.PRNGKey(5)
    success, kills, failure, length, ran = program(params, key, env_params, grounder)
    cap = 3 * limit  # every recorded episode has ended by then: two rounds of at most 12 steps

    @jax.jit
    def reference(params, key):  # every step up to the cap, as a scan
        stepper = own.make_stepper(env_params, grounder)
        k_reset, k_run = jax.random.split(key)
        carry = stepper.reset(k_reset, slots, stagger=False)

        def body(carry, t):
            carry, _, stats, _, _ = stepper.step(params, carry, jax.random.fold_in(k_run, t), None)
            return carry, (stats.done, stats.done & stats.success, stats.done & stats.failure, stats.kills)

        return jax.lax.scan(body, carry, jnp.arange(cap))[1]

    done, wins, fails, kill = (np.asarray(a) for a in reference(params, key))
    want = {name: np.zeros(episodes, int) for name in ("success", "failure", "kills", "length")}
    ids, next_id, last_end = list(range(slots)), slots, None
    for t in range(cap):
        for s in range(slots):
            e = ids[s]
            if e < episodes:
                want["length"][e] += 1
                want["kills"][e] += kill[t, s]
                want["success"][e] += wins[t, s]
                want["failure"][e] += fails[t, s]
            if done[t, s]:
                ids[s], next_id = next_id, next_id + 1
        if last_end is None and all(want["length"][e] and not any(ids[s] == e for s in range(slots))
                                    for e in range(episodes)):
            last_end = t + 1
    assert last_end is not None and int(ran) == last_end  # stopped at the end of the last recorded episode
    for name, got in (("success", success), ("failure", failure), ("kills", kills), ("length", length)):
        np.testing.assert_array_equal(got, want[name], err_msg=name)
    assert (length >= 1).all() and (length <= limit).all() and (success + failure <= 1).all()
    assert done[:, :].sum() >= episodes  # the queue did start episodes beyond the first three


def test_exported_policy_evaluates_as_its_run(tiny_run, tiny_run_evaluated, tmp_path):
    from copl_jax.evaluate import evaluate
    from copl_jax.policy import export_policy, load_agent, load_policy
    from copl_jax.train.run import load_run

    run = tiny_run
    _, params, update = load_run(run)
    full = export_policy(run, tmp_path / "p32.npz", dtype="float32")
    half = export_policy(run, tmp_path / "p16.npz")
    assert full["update"] == half["update"] == update == 2 and full["env_steps"] == 80
    assert half["bytes"] < full["bytes"] and half["parameters"] == full["parameters"] > 1000
    cfg32, p32, _ = load_policy(tmp_path / "p32.npz", expected_sha256=full["sha256"])
    _, p16, _ = load_agent(tmp_path / "p16.npz")
    assert cfg32 == load_run(run)[0]
    for a, b, c in zip(jax.tree.leaves(params), jax.tree.leaves(p32), jax.tree.leaves(p16)):
        np.testing.assert_array_equal(a, b)
        assert c.dtype == np.float32
        np.testing.assert_allclose(c, a, rtol=1e-3, atol=1e-4)
    with pytest.raises(ValueError, match="does not match the expected"):
        load_policy(tmp_path / "p32.npz", expected_sha256="0" * 64)
    with pytest.raises(ValueError, match="dtype='int8'"):
        export_policy(run, tmp_path / "p8.npz", dtype="int8")
    with pytest.raises(ValueError, match="not a policy file"):
        load_policy(run.parent / "grounding" / "grounding.npz")

    from_run, _, _ = tiny_run_evaluated
    from_file, _, _ = evaluate(str(tmp_path / "p32.npz"), episodes=EVAL_EPISODES, envs=EVAL_SLOTS)
    keep = ("instruction", "episodes", "success", "precision", "mean_length", "env_steps")
    same = lambda rows: [{k: None if r[k] != r[k] else r[k] for k in keep} for r in rows]  # noqa: E731 (nan: None)
    assert same(from_file) == same(from_run)


def small_policy(tmp_path, monkeypatch, name="policy.npz"):
    """A policy file and its sidecar as ``export_policy`` writes them, from a stand-in run (nothing trained): a
    default config and 40 KB of random parameters over two seeds."""
    from copl_jax.policy import export_policy

    rng = np.random.default_rng(0)
    params = {"actor": {"w": rng.normal(size=(2, 100, 50)), "b": np.zeros((2, 50))}, "critic": {"w": np.ones((2, 5))}}
    monkeypatch.setattr("copl_jax.train.run.load_run", lambda run_dir: (RunConfig(), params, 7))
    entry = export_policy(tmp_path / "run", tmp_path / name)
    return tmp_path / name, entry


def one_line(message: str) -> None:
    assert "\n" not in message and "Traceback" not in message, message


def test_a_damaged_or_truncated_policy_file_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    import hashlib
    import json

    from copl_jax import evaluate as ev
    from copl_jax.policy import PolicyFileError, load_agent, load_policy

    path, entry = small_policy(tmp_path, monkeypatch)
    assert json.loads(path.with_suffix(".json").read_text()) == entry and entry["file"] == "policy.npz"
    cfg, params, update = load_policy(path)
    assert cfg == RunConfig() and update == 7 and params["actor"]["w"].shape == (2, 100, 50)
    good = path.read_bytes()

    damaged = bytearray(good)
    damaged[len(good) // 2:len(good) // 2 + 4] = bytes(255 - b for b in damaged[len(good) // 2:len(good) // 2 + 4])
    path.write_bytes(bytes(damaged))
    with pytest.raises(PolicyFileError) as e:
        load_agent(path)
    found = hashlib.sha256(damaged).hexdigest()
    message = str(e.value)
    one_line(message)
    assert message.startswith(f"{path} is damaged: sha256 {found} does not match the expected {entry['sha256']} "
                              f"(recorded in {path.with_suffix('.json')})") and "bytes" not in message

    path.write_bytes(good[:len(good) // 3])  # truncated
    with pytest.raises(PolicyFileError, match=rf"does not match the expected {entry['sha256']} .*; "
                                              rf"{len(good) // 3:,} bytes, expected {len(good):,} \(truncated\)"):
        load_policy(path)
    # the command says it in one line, with one "error:" prefix
    monkeypatch.delenv("COPL_JAX_DEBUG", raising=False)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as exit_:
        ev.main([f"run={path}", "progress=false"])
    err = capsys.readouterr().err
    assert exit_.value.code == 1 and err.count("\n") == 1 and err.startswith(f"error: {path} is damaged: sha256 ")

    # without a sidecar it still loads; a damaged file is then refused as unreadable, in one line
    path.with_suffix(".json").unlink()
    path.write_bytes(good)
    assert load_policy(path)[2] == 7
    for broken in (bytes(damaged), good[:len(good) // 3]):
        path.write_bytes(broken)
        with pytest.raises(PolicyFileError, match=rf"^{path} is not a readable policy file \(\w+: .+\); accepted"):
            load_policy(path)
        with pytest.raises(PolicyFileError) as e:
            load_policy(path)
        one_line(str(e.value))


def test_the_evaluation_report_names_the_evaluated_file_relative_to_the_working_directory(tmp_path, monkeypatch):
    from copl_jax import evaluate as ev

    policy = tmp_path / "runs" / "key" / "policy.npz"
    policy.parent.mkdir(parents=True)
    policy.write_bytes(b"stands for a policy: evaluate() is faked")
    rows = [{"instruction": "hunt a cow", "seed": 0, "episodes": 2, "success": 0.5, "precision": 1.0,
             "mean_length": 9.0, "env_steps": 40, "seconds": 0.1}]
    cfg = dataclasses.replace(RunConfig(), env="hunt_cow", out_dir="/far/away/training/machine/run")
    monkeypatch.setattr(ev, "evaluate", lambda *a, **k: (rows, cfg, 3))
    monkeypatch.chdir(tmp_path)
    ev.main([f"run={policy}", "env=hunt_cow", "episodes=2", "progress=false"])
    report = (policy.parent / "policy_eval_hunt_cow.md").read_text().splitlines()
    assert report[0] == "# Evaluation of `runs/key/policy.npz` on `hunt_cow`"
    assert report[2].endswith("Command: `python -m copl_jax.evaluate run=runs/key/policy.npz env=hunt_cow episodes=2 "
                              "progress=false`")
    outside = tmp_path.parent / f"{tmp_path.name}-out" / "eval"
    outside.parent.mkdir()
    ev.main(["run=runs/key", f"out={outside}", "progress=false"])  # a path outside the working directory: as given
    report = outside.with_suffix(".md").read_text().splitlines()
    assert report[0] == "# Evaluation of `runs/key` on `hunt_cow`" and f"out={outside} " in report[2]


def test_an_evaluated_cell_names_its_archived_copy(tmp_path, monkeypatch):
    """evaluate_cell's report and command (the evaluation run from the checkout's root on the run directory)
    name the archived copy, as a fresh checkout has it."""
    import json

    from copl_jax import evaluate as ev
    from copl_jax import experiment

    class Cell(experiment.Cell):
        def splits(self):
            return [("seen", "hunt_cow")]

    monkeypatch.setattr(experiment, "ROOT", tmp_path)  # as if the tmp folder were the checkout
    cell = Cell("copl-s0", 0, tmp_path / "runs", tmp_path / "results")
    cell.dir.mkdir(parents=True)
    (cell.dir / "policy.npz").write_bytes(b"exported")
    rows = [{"instruction": "hunt a cow", "seed": 0, "episodes": 2, "success": 0.5, "precision": 1.0,
             "mean_length": 9.0, "env_steps": 40, "seconds": 0.1}]
    monkeypatch.setattr(ev, "evaluate", lambda *a, **k: (rows, RunConfig(), 3))

    def call(cmd, cwd, **_):  # the evaluation's process, in this one
        assert cmd[1:3] == ["-m", "copl_jax.evaluate"]
        monkeypatch.chdir(cwd)
        ev.main(cmd[3:])
        return 0

    monkeypatch.setattr(experiment.subprocess, "call", call)
    experiment.evaluate_cell(cell, episodes=2, world_seed=4321, dry_run=False)
    kept = "results/runs/copl-s0"
    command = (f"python -m copl_jax.evaluate run={kept}/policy.npz env=hunt_cow episodes=2 world_seed=4321 "
               f"out={kept}/eval_seen")
    assert json.loads((cell.dir / "eval_seen.json").read_text())["command"] == command
    report = (cell.dir / "eval_seen.md").read_text().splitlines()
    assert report[0] == f"# Evaluation of `{kept}/policy.npz` on `hunt_cow`"
    assert report[2].endswith(f"Command: `{command} progress=false`")
    assert sorted(p.name for p in cell.dir.iterdir()) == ["eval.log", "eval_seen.csv", "eval_seen.json",
                                                          "eval_seen.md", "policy.npz"]


def test_chunked_grounding_forward_equals_one_batch(tiny_trainer):
    from copl_jax.grounding.clip import encode_frames
    from copl_jax.train.rollout import encode_frames_chunked

    rgb = jax.random.randint(jax.random.PRNGKey(1), (21, 8, 12, 3), 0, 256).astype(jnp.uint8)  # 21 = 2 x 8 + 5
    params = tiny_trainer.grounder.params
    wholes = jax.jit(encode_frames)(params, rgb)  # one program (op by op, each op would compile on its own)
    for chunk in (8, 16):  # 8: three calls of 7 frames; 16: two calls of 11, one frame padded
        chunked_fn = jax.jit(lambda p, x: encode_frames_chunked(p, x, chunk))
        for whole, chunked in zip(wholes, chunked_fn(params, rgb)):
            assert whole.shape == chunked.shape
            np.testing.assert_allclose(chunked, whole, rtol=1e-4, atol=1e-5)


def test_chunk_size_avoids_padding():
    from copl_jax.train.rollout import chunk_size

    assert chunk_size(9) == 9  # at most one call's worth: one call
    assert chunk_size(36) == 12  # 32 envs + 4 final slots: 3 x 12, where 3 x 16 would pad 12 frames
    assert chunk_size(72) == 12 and chunk_size(288) == 16 and chunk_size(40) == 10
    assert chunk_size(17) == 9  # no divisor in [8, 16]: 2 calls of 9, one padded frame
    assert chunk_size(21, 8) == 7 and chunk_size(9, 8) == 5
    for frames in range(1, 300):
        size = chunk_size(frames)
        calls = -(-frames // size)
        assert size <= 16 and calls * size - frames < calls, frames  # under one padded frame per call
