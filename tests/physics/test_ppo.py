"""PPO on the tracking env: separate actor / critic learning rates, a short run that raises the
mean reward on the 1-s standing reference, and checkpoints that resume exactly."""

from __future__ import annotations

from dataclasses import replace

import torch

from hoigen.physics.constants import PPOConfig
from hoigen.physics.env import TrackingEnv
from hoigen.physics.ppo import load_checkpoint, make_algorithm, policy_from_checkpoint, train

# Small and fast: large initial action noise that the policy learns to shed.
SMOKE = replace(PPOConfig(), actor_lr=1e-2, critic_lr=1e-3, init_std=1.0, hidden_dims=(64, 64), batch_size=64)
ITERATIONS = 12
EVAL_STEPS = 8


def stochastic_reward(alg, env) -> float:
    """Mean reward of the stochastic policy over EVAL_STEPS steps from frame 0 in every env."""
    torch.manual_seed(1)
    env.reset(torch.arange(env.num_envs), torch.zeros(env.num_envs, dtype=torch.long))
    obs, total = env.get_observations(), 0.0
    with torch.inference_mode():
        for _ in range(EVAL_STEPS):
            obs, rew, _, _ = env.step(alg.actor(obs, stochastic_output=True))
            total += float(rew.mean())
    return total / EVAL_STEPS


def test_separate_actor_and_critic_learning_rates(tracking_setup):
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 2, threads=1)
    alg = make_algorithm(env, PPOConfig(hidden_dims=(32,)))
    lrs = [g["lr"] for g in alg.optimizer.param_groups]
    assert lrs == [5e-6, 1e-4]
    actor_ids = {id(p) for p in alg.actor.parameters()}
    assert {id(p) for p in alg.optimizer.param_groups[0]["params"]} == actor_ids
    assert alg.schedule == "fixed"


def test_short_run_raises_mean_reward_and_resumes(tracking_setup, tmp_path):
    torch.manual_seed(0)
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 8, threads=1, seed=0)
    before = stochastic_reward(make_algorithm(env, SMOKE), env)  # the same initial policy as train's
    torch.manual_seed(0)
    seen = []
    alg, state = train(env, SMOKE, ITERATIONS, tmp_path, save_every=4,
                       progress=lambda done, total, stats: seen.append((done, total)))
    assert seen[-1] == (ITERATIONS, ITERATIONS)
    after = stochastic_reward(alg, env)
    assert after > before + 0.02, (before, after)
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
    assert torch.allclose(act(obs), alg.get_policy()(obs))
    _, resumed = train(env, SMOKE, 2, tmp_path, resume=True)
    assert resumed["iteration"] == ITERATIONS + 2 and len(resumed["history"]) == ITERATIONS + 2
