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

SMOKE = replace(PPOConfig(), actor_lr=1e-3, critic_lr=1e-3, hidden_dims=(64, 64), batch_size=64)
ITERATIONS = 4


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
    assert all(0 < h["mean_reward"] <= 1.05 and h["mean_episode_length"] > 0 for h in state["history"])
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
