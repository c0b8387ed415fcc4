"""PPO on the tracking env: separate actor / critic learning rates, a short run that raises the
mean reward on the 1-s standing reference, and checkpoints that resume exactly."""

from __future__ import annotations

from dataclasses import replace

import torch

from hoigen.physics.constants import PPOConfig
from hoigen.physics.env import TrackingEnv
from hoigen.physics.ppo import (
    load_checkpoint,
    make_algorithm,
    policy_from_checkpoint,
    train,
)
from hoigen.physics.reward import MAX_REWARD

SMOKE = replace(PPOConfig(), actor_lr=1e-3, critic_lr=1e-3, hidden_dims=(64, 64), batch_size=64)
ITERATIONS = 4

# The smoke run on CPU: 32 envs x 16 steps (512 samples, 2 minibatches of the paper's 256) per
# iteration, 10 Adam steps; the paper's rates (actor 5e-6) are for 2048 envs, 64 minibatches x 5
# epochs per iteration, and thousands of iterations.
SMOKE_RUN = replace(PPOConfig(), actor_lr=3e-4, critic_lr=1e-3, hidden_dims=(64, 64), steps_per_env=16)
SMOKE_RUN_ENVS = 32
SMOKE_RUN_ITERATIONS = 30
EVAL_ROLLOUTS = 64
REWARD_MARGIN = 0.015


def test_separate_actor_and_critic_learning_rates(tracking_setup):
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 2, threads=1)
    alg = make_algorithm(env, PPOConfig(hidden_dims=(32,)))
    lrs = [g["lr"] for g in alg.optimizer.param_groups]
    assert lrs == [5e-6, 1e-4]
    actor_ids = {id(p) for p in alg.actor.parameters()}
    assert {id(p) for p in alg.optimizer.param_groups[0]["params"]} == actor_ids
    assert alg.schedule == "fixed"


def test_an_update_makes_better_than_average_actions_more_likely(tracking_setup):
    """The PPO step on one batch: actions with positive advantage gain log-probability, those with
    negative advantage lose it (the surrogate objective's direction)."""
    torch.manual_seed(0)
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 8, threads=1, seed=0)
    alg = make_algorithm(env, SMOKE)
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(SMOKE.steps_per_env):
            actions = alg.act(obs)
            obs, rew, dones, extras = env.step(actions)
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)
    st = alg.storage
    batch_obs = st.observations.flatten(0, 1).clone()
    batch_actions = st.actions.flatten(0, 1).clone()
    adv = st.advantages.flatten().clone()

    def log_prob():
        with torch.no_grad():
            alg.actor(batch_obs, stochastic_output=True)
            return alg.actor.get_output_log_prob(batch_actions).clone()

    alg.actor.update_normalization(batch_obs)  # what update() does at its end, so both see one input scale
    before = log_prob()
    alg.update()
    after = log_prob()
    gain = after - before
    assert float((gain * adv.sign()).mean()) > 0
    assert float(gain[adv > 0].mean()) > float(gain[adv < 0].mean())


def test_training_checkpoints_and_resumes(tracking_setup, tmp_path):
    torch.manual_seed(0)
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 4, threads=1, seed=0)
    seen = []
    alg, state = train(env, SMOKE, ITERATIONS, tmp_path, save_every=2,
                       progress=lambda done, total, stats: seen.append((done, total)))
    assert seen[-1] == (ITERATIONS, ITERATIONS)
    assert all(0 < h["mean_reward"] <= MAX_REWARD and h["mean_episode_length"] > 0 for h in state["history"])
    assert (tmp_path / "policy.safetensors").is_file() and (tmp_path / "policy.json").is_file()
    assert not list(tmp_path.glob("*.pt"))  # no pickles

    # The checkpoint restores the same policy and the optimizer's state.
    alg2 = make_algorithm(env, SMOKE)
    saved = load_checkpoint(tmp_path, alg2)
    assert saved["iteration"] == ITERATIONS
    obs = env.get_observations()
    with torch.inference_mode():
        assert torch.allclose(alg.get_policy()(obs), alg2.get_policy()(obs))
    opt1, opt2 = alg.optimizer.state_dict()["state"], alg2.optimizer.state_dict()["state"]
    assert torch.equal(opt1[0]["exp_avg"], opt2[0]["exp_avg"])
    act = policy_from_checkpoint(tmp_path, env)
    with torch.inference_mode():
        assert torch.allclose(act(obs), alg.get_policy()(obs))
    _, resumed = train(env, SMOKE, 1, tmp_path, resume=True)
    assert resumed["iteration"] == ITERATIONS + 1 and len(resumed["history"]) == ITERATIONS + 1


def test_training_keeps_the_best_evaluated_policy(tracking_setup, tmp_path):
    """With an evaluation, the policy of the best score (here the one after the first iteration)
    is kept in best/ and returned; the last one stays in the folder for --resume."""
    from hoigen.physics.ppo import BEST_DIR

    torch.manual_seed(0)
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 2, threads=1, seed=0)
    scores = iter([0.1, 0.5, 0.3])
    snapshots = []
    obs = env.get_observations().clone()  # one input to compare the policies on

    def evaluate(alg):
        with torch.inference_mode():
            snapshots.append(alg.get_policy()(obs).clone())
        return next(scores)

    alg, state = train(env, SMOKE, 2, tmp_path, evaluate=evaluate, eval_every=1)
    assert [e["iteration"] for e in state["evaluations"]] == [0, 1, 2]
    assert state["best"] == {"iteration": 1, "score": 0.5}
    assert load_checkpoint(tmp_path / BEST_DIR, make_algorithm(env, SMOKE))["iteration"] == 1
    assert load_checkpoint(tmp_path, make_algorithm(env, SMOKE))["iteration"] == 2
    with torch.inference_mode():
        assert torch.allclose(alg.get_policy()(obs), snapshots[1])  # the best one is returned
        assert not torch.allclose(snapshots[2], snapshots[1])
        assert torch.allclose(policy_from_checkpoint(tmp_path, env)(obs), snapshots[1])


def test_a_time_limit_stops_training_after_the_iteration_that_passes_it(tracking_setup, tmp_path):
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 2, threads=1, seed=0)
    _, state = train(env, SMOKE, 50, tmp_path, time_limit_s=0.0)
    assert state["iteration"] == 1 and load_checkpoint(tmp_path, make_algorithm(env, SMOKE))["iteration"] == 1


def stochastic_reward(setup, alg, rollouts: int = EVAL_ROLLOUTS, seed: int = 123) -> float:
    """Mean reward per step of `rollouts` rollouts of the stochastic policy (its mean plus noise of
    its own std) over the whole reference from frame 0, without early termination. The noise is
    the same draws z for every policy (action = mean + std z), so two policies are compared on the
    same draws; the global random stream is left as it was."""
    env = TrackingEnv(setup.humanoid, setup.reference, rollouts, threads=1, terminate=False, auto_reset=False)
    env.reset(torch.arange(rollouts), torch.zeros(rollouts, dtype=torch.long))
    noise = torch.Generator().manual_seed(seed)
    actor = alg.get_policy()
    obs, total = env.get_observations(), torch.zeros(rollouts)
    with torch.inference_mode(), torch.random.fork_rng():  # the actor's own sample is thrown away
        for _ in range(env.T - 1):
            actor(obs, stochastic_output=True)
            z = torch.randn(rollouts, env.num_actions, generator=noise)
            obs, rew, _, _ = env.step(actor.output_mean + actor.output_std * z)
            total += rew
    return float(total.mean()) / (env.T - 1)


def smoke_run(setup, cfg: PPOConfig, folder, seed: int = 0) -> tuple[float, float]:
    """stochastic_reward of a fresh policy before and after SMOKE_RUN_ITERATIONS of PPO with `cfg`."""
    torch.manual_seed(seed)
    env = TrackingEnv(setup.humanoid, setup.reference, SMOKE_RUN_ENVS, threads=1, seed=seed)
    alg = make_algorithm(env, cfg)
    before = stochastic_reward(setup, alg)
    alg, _ = train(env, cfg, SMOKE_RUN_ITERATIONS, folder, save_every=SMOKE_RUN_ITERATIONS, alg=alg)
    return before, stochastic_reward(setup, alg)


def test_a_short_run_raises_the_mean_reward_of_the_policy(tracking_setup, tmp_path):
    """30 PPO iterations (32 envs x 16 steps each) on the 1-s standing reference raise the mean
    reward of the stochastic policy by more than REWARD_MARGIN, on the same noise draws before and
    after. The deterministic policy could not show it: the untrained policy's mean is the PD-only
    baseline, which already earns 1.0499 of MAX_REWARD (1.05) per step here, while the exploration
    noise (0.2 x ACTION_SCALE_RAD on every joint) costs about 0.2 of it. PPO gains mostly by
    reacting to the errors the noise causes (its std barely moves in 30 iterations). Seeds 0-3 gained 0.028-0.043; with learning rates 0 (only the
    observation normalizers move) the same run moved it by under 0.002."""
    before, after = smoke_run(tracking_setup, SMOKE_RUN, tmp_path)
    assert after > before + REWARD_MARGIN, (before, after)
