"""PPO training of the tracking policy on rsl_rl's PPO, with the paper's separate actor and critic
learning rates, a progress callback, and checkpoints as safetensors + JSON (never pickles)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import torch
from rsl_rl.algorithms import PPO

from hoigen.errors import HoigenError
from hoigen.io.atomic import atomic_path, write_text
from hoigen.physics.constants import PPOConfig
from hoigen.physics.reward import MAX_REWARD

CHECKPOINT_WEIGHTS = "policy.safetensors"
CHECKPOINT_STATE = "policy.json"
CHECKPOINT_VERSION = 1
BEST_DIR = "best"  # inside the checkpoint folder: the policy with the best evaluation so far


class DualLrPPO(PPO):
    """rsl_rl's PPO with one Adam optimizer of two parameter groups: actor at `actor_lr`, critic at
    `critic_lr` (rsl_rl uses one learning rate for both); the schedule is fixed."""

    def __init__(self, actor, critic, storage, actor_lr: float = 5e-6, critic_lr: float = 1e-4, **kwargs):
        kwargs["schedule"] = "fixed"
        kwargs.pop("learning_rate", None)
        super().__init__(actor, critic, storage, learning_rate=critic_lr, **kwargs)
        self.optimizer = torch.optim.Adam([
            {"params": list(self.actor.parameters()), "lr": actor_lr},
            {"params": list(self.critic.parameters()), "lr": critic_lr},
        ])


def train_config(cfg: PPOConfig, num_envs: int) -> dict:
    """rsl_rl's train_cfg for `cfg` with `num_envs` environments (batch size kept as the paper's)."""
    samples = num_envs * cfg.steps_per_env
    return {
        "num_steps_per_env": cfg.steps_per_env,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": DualLrPPO, "actor_lr": cfg.actor_lr, "critic_lr": cfg.critic_lr,
            "gamma": cfg.gamma, "lam": cfg.lam, "clip_param": cfg.clip, "num_learning_epochs": cfg.epochs,
            "num_mini_batches": max(1, samples // cfg.batch_size), "entropy_coef": cfg.entropy_coef,
            "max_grad_norm": cfg.max_grad_norm, "desired_kl": None,
            "use_clipped_value_loss": cfg.clip_value_loss,
        },
        "actor": {"class_name": "MLPModel", "hidden_dims": list(cfg.hidden_dims), "activation": "elu",
                  "obs_normalization": True,
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": cfg.init_std}},
        "critic": {"class_name": "MLPModel", "hidden_dims": list(cfg.hidden_dims), "activation": "elu",
                   "obs_normalization": True},
        "multi_gpu": None,
    }


# The actor's output layer starts this small, so the untrained policy is close to the PD-only
# baseline (zero residual) instead of a random offset on every joint.
ACTOR_OUTPUT_INIT_SCALE = 0.01


def initial_value(cfg: PPOConfig) -> float:
    """The critic's starting output: the return of tracking perfectly, MAX_REWARD / (1 - gamma)
    (21 at the paper's gamma 0.95), the scale of the returns. The untrained policy's mean is the
    PD-only baseline, which earns near MAX_REWARD per step on a reference it can follow, its
    exploration noise somewhat less. A critic starting at 0 is off by the whole return at first,
    and until it catches up the advantages measure its error (how many steps are left in the
    rollout buffer) rather than the actions."""
    return MAX_REWARD / (1.0 - cfg.gamma)


def _output_layer(model) -> torch.nn.Linear:
    return [m for m in model.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]


def make_algorithm(env, cfg: PPOConfig) -> DualLrPPO:
    """The PPO algorithm (actor, critic, rollout storage) for `env`; the actor starts near a zero
    residual (ACTOR_OUTPUT_INIT_SCALE), the critic at initial_value(cfg)."""
    with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints the networks
        alg = DualLrPPO.construct_algorithm(env.get_observations(), env, train_config(cfg, env.num_envs),
                                            str(env.device))
    with torch.no_grad():
        last = _output_layer(alg.actor)
        last.weight.mul_(ACTOR_OUTPUT_INIT_SCALE)
        last.bias.zero_()
        _output_layer(alg.critic).bias.fill_(initial_value(cfg))
    return alg


# --- checkpoints ----------------------------------------------------------------------------------


def save_checkpoint(folder: Path, alg: DualLrPPO, state: dict) -> None:
    """Write actor, critic and optimizer tensors (safetensors) and `state` (JSON) into `folder`."""
    from safetensors.torch import save_file

    tensors = {f"actor.{k}": v.detach().cpu().contiguous() for k, v in alg.actor.state_dict().items()}
    tensors.update({f"critic.{k}": v.detach().cpu().contiguous() for k, v in alg.critic.state_dict().items()})
    opt = alg.optimizer.state_dict()
    steps = {}
    for i, s in opt["state"].items():
        for key, value in s.items():
            if key == "step":
                steps[str(i)] = float(value)
            else:
                tensors[f"optim.{i}.{key}"] = value.detach().cpu().contiguous()
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / CHECKPOINT_WEIGHTS, force=True) as tmp:
        save_file(tensors, str(tmp))
    state = {**state, "version": CHECKPOINT_VERSION, "optimizer_steps": steps,
             "lrs": [g["lr"] for g in opt["param_groups"]]}
    write_text(folder / CHECKPOINT_STATE, json.dumps(state, indent=1), force=True)


def read_state(folder: Path) -> dict:
    """The JSON state of a checkpoint; HoigenError when there is none."""
    path = Path(folder) / CHECKPOINT_STATE
    if not path.is_file() or not (Path(folder) / CHECKPOINT_WEIGHTS).is_file():
        raise HoigenError(f"{folder} holds no tracker checkpoint ({CHECKPOINT_WEIGHTS} + {CHECKPOINT_STATE}); "
                          "train one with `hoigen track` first.")
    return json.loads(path.read_text(encoding="utf-8"))


def load_checkpoint(folder: Path, alg: DualLrPPO, optimizer: bool = True) -> dict:
    """Load a checkpoint written by save_checkpoint into `alg`; returns its JSON state."""
    from safetensors.torch import load_file

    state = read_state(folder)
    tensors = load_file(str(Path(folder) / CHECKPOINT_WEIGHTS), device=str(alg.device))

    def part(prefix: str) -> dict:
        return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}

    try:
        alg.actor.load_state_dict(part("actor."))
        alg.critic.load_state_dict(part("critic."))
    except RuntimeError as err:
        raise HoigenError(f"the checkpoint in {folder} was trained for another humanoid or scene ({err}); "
                          "train again with --force.") from None
    if optimizer:
        opt = alg.optimizer.state_dict()
        groups = {}
        for key, value in part("optim.").items():
            i, name = key.split(".", 1)
            groups.setdefault(int(i), {})[name] = value
        for i, s in groups.items():
            s["step"] = torch.tensor(state["optimizer_steps"][str(i)])
        opt["state"] = groups
        alg.optimizer.load_state_dict(opt)
    return state


# --- training -------------------------------------------------------------------------------------


def train(env, cfg: PPOConfig, iterations: int, folder: Path, resume: bool = False, save_every: int = 10,
          progress: Callable[[int, int, dict], None] | None = None,
          state_extra: dict | None = None, alg: DualLrPPO | None = None,
          time_limit_s: float | None = None, evaluate: Callable[[DualLrPPO], float] | None = None,
          eval_every: int = 20) -> tuple[DualLrPPO, dict]:
    """Train a policy on `env` for `iterations` PPO iterations, checkpointing into `folder` every
    `save_every` iterations and at the end. resume: continue from the checkpoint in `folder`.
    progress(done, total, stats) gets mean reward per step and mean episode length (steps);
    state_extra: more JSON kept in the checkpoint's state (the clip's frames); alg: an algorithm
    from make_algorithm to train instead of a new one; time_limit_s: stop (and checkpoint) after
    the iteration that passes this much training time in this call; evaluate(alg) -> score (higher
    is better, e.g. the mean reward of a deterministic rollout) runs before training and every
    `eval_every` iterations: the best-scoring policy is kept in folder/best (BEST_DIR) and is the
    one `alg` holds on return (the last one stays in `folder`, for --resume).
    Returns the algorithm and the final state (iteration, history)."""
    alg = alg or make_algorithm(env, cfg)
    state = {"iteration": 0, "history": [], "config": asdict(cfg), "num_envs": env.num_envs,
             "obs_dim": int(env.get_observations()["policy"].shape[-1]), "num_actions": env.num_actions,
             **(state_extra or {})}
    if resume:
        state = load_checkpoint(folder, alg)
    start = int(state["iteration"])
    obs = env.get_observations()
    ep_len = torch.zeros(env.num_envs)
    best = state.get("best", {"iteration": None, "score": -float("inf")})

    def check(it: int) -> None:
        if evaluate is None:
            return
        score = float(evaluate(alg))
        state.setdefault("evaluations", []).append({"iteration": it, "score": score})
        if score > best["score"]:
            best.update(iteration=it, score=score)
            state["best"] = dict(best)
            save_checkpoint(folder / BEST_DIR, alg, state)

    alg.train_mode()
    began = time.perf_counter()
    if evaluate is not None and not state.get("evaluations"):
        check(start)
    for it in range(start, start + iterations):
        t0 = time.perf_counter()
        rewards, lengths = [], []
        with torch.inference_mode():
            for _ in range(cfg.steps_per_env):
                actions = alg.act(obs)
                obs, rew, dones, extras = env.step(actions)
                alg.process_env_step(obs, rew, dones, extras)
                rewards.append(rew.mean().item())
                ep_len += 1
                done = dones.cpu()
                lengths += ep_len[done].tolist()
                ep_len[done] = 0
            alg.compute_returns(obs)
        losses, _ = alg.update()
        stats = {"iteration": it + 1, "mean_reward": sum(rewards) / len(rewards),
                 "mean_episode_length": sum(lengths) / len(lengths) if lengths else float(ep_len.mean()),
                 "value_loss": losses["value"], "seconds": time.perf_counter() - t0}
        state["history"].append(stats)
        state["iteration"] = it + 1
        out_of_time = time_limit_s is not None and time.perf_counter() - began >= time_limit_s
        last = it + 1 == start + iterations or out_of_time
        if (it + 1 - start) % eval_every == 0 or last:
            check(it + 1)
        if (it + 1 - start) % save_every == 0 or last:
            save_checkpoint(folder, alg, state)
        if progress is not None:
            progress(it + 1 - start, iterations, stats)
        if out_of_time:
            break
    if evaluate is not None and checkpoint_exists(folder / BEST_DIR):
        load_checkpoint(folder / BEST_DIR, alg, optimizer=False)
    return alg, state


def policy_from_checkpoint(folder: Path, env, cfg: PPOConfig | None = None) -> Callable[[torch.Tensor], torch.Tensor]:
    """The deterministic policy (obs TensorDict -> actions) of the checkpoint in `folder` (its
    best-evaluated one, folder/best, when training kept one)."""
    if checkpoint_exists(Path(folder) / BEST_DIR):
        folder = Path(folder) / BEST_DIR
    state = read_state(folder)
    saved = state.get("config", {})
    cfg = cfg or PPOConfig(**{k: (tuple(v) if k == "hidden_dims" else v) for k, v in saved.items()})
    alg = make_algorithm(env, cfg)
    load_checkpoint(folder, alg, optimizer=False)
    alg.eval_mode()
    actor = alg.get_policy()

    def act(obs):
        with torch.inference_mode():
            return actor(obs)

    return act


def checkpoint_exists(folder: str | os.PathLike) -> bool:
    return (Path(folder) / CHECKPOINT_STATE).is_file()
