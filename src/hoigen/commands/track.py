"""`hoigen track` (PPO physics tracking of a run's motion → tracked.npz) and `hoigen eval tracking`
(the PPO policy against the PD-only baseline)."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import console, subgroup


def _check_physics_extra() -> None:
    from hoigen.errors import HoigenError

    try:
        import rsl_rl  # noqa: F401
    except ImportError:
        raise HoigenError("physics tracking needs rsl-rl-lib; install it with `pip install 'hoigen[physics]'`.") from None


def _table(rows: list[dict], title: str):
    from rich.table import Table

    t = Table("policy", "E_h cm", "E_o cm", "falls", "goals reached", title=title)
    for r in rows:
        goals = [n for n, o in r["objects"].items() if o["goal_reached"]]
        t.add_row(r["policy"], f"{r['E_h_cm']:.2f}", "-" if r["E_o_cm"] is None else f"{r['E_o_cm']:.2f}",
                  str(r["falls"]), f"{len(goals)}/{len(r['objects'])}")
    return t


def register(app: typer.Typer) -> None:
    @app.command("track")
    def track_cmd(
        run_dir: Path = typer.Argument(..., help="Run folder with motion.npz and scene.json."),
        iterations: int = typer.Option(1000, "--iterations", help="PPO iterations (each: envs x 8 steps)."),
        envs: int = typer.Option(2048, "--envs", help="Parallel environments (the paper: 2048 on a GPU)."),
        device: str = typer.Option("cpu", "--device", help="cpu (MuJoCo threads) or cuda (mujoco-warp)."),
        resume: bool = typer.Option(False, "--resume", help="Continue the checkpoint in RUN_DIR/tracker."),
        policy: str = typer.Option("ppo", "--policy", help="ppo, or none: the PD-only baseline (no training)."),
        frames: str | None = typer.Option(None, "--frames", help="Track a clip START:END (frames)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the start frames."),
        threads: int | None = typer.Option(None, "--threads", help="CPU simulation threads (default: all)."),
        actor_lr: float = typer.Option(5e-6, "--actor-lr", help="Policy learning rate (the paper's 5e-6)."),
        critic_lr: float = typer.Option(1e-4, "--critic-lr", help="Critic learning rate (the paper's 1e-4)."),
        force: bool = typer.Option(False, "--force", help="Start over: replace the checkpoint and outputs."),
        minutes: float | None = typer.Option(None, "--minutes", help="Stop training after this many minutes."),
        init_std: float = typer.Option(0.2, "--init-std", help="Initial action noise (units of 0.5 rad)."),
        hidden: str = typer.Option("1024,512", "--hidden", help="Actor and critic hidden layers (the paper's)."),
    ) -> None:
        """Make the motion physically plausible: train a PPO tracker in MuJoCo, write tracked.npz."""
        from dataclasses import replace

        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        from hoigen.errors import HoigenError
        from hoigen.physics.constants import PPOConfig
        from hoigen.physics.run import track

        _check_physics_extra()
        try:
            dims = tuple(int(v) for v in hidden.split(","))
        except ValueError:
            raise HoigenError(f"--hidden {hidden!r} must be layer sizes separated by commas, e.g. 1024,512.") from None
        if not dims or min(dims) < 1 or init_std <= 0:
            raise HoigenError("--hidden needs positive layer sizes and --init-std a positive number.")
        cfg = replace(PPOConfig(), actor_lr=actor_lr, critic_lr=critic_lr, init_std=init_std, hidden_dims=dims)
        with Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("reward {task.fields[reward]:.3f}  episode {task.fields[length]:.0f} steps"),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            task = bar.add_task("ppo", total=iterations if policy == "ppo" else 0, reward=0.0, length=0.0)

            def on_iteration(done, total, stats):
                bar.update(task, completed=done, reward=stats["mean_reward"], length=stats["mean_episode_length"])

            rep = track(run_dir, iterations=iterations, envs=envs, device=device, resume=resume, policy=policy,
                        frames=frames, seed=seed, threads=threads, force=force, cfg=cfg, progress=on_iteration,
                        time_limit_s=None if minutes is None else 60.0 * minutes)
        console.print(_table([rep], f"tracking of {run_dir} (frames {rep['frames'][0]}-{rep['frames'][1]})"))
        console.print(f"wrote {Path(run_dir) / 'tracked.npz'} and {Path(run_dir) / 'tracking.json'}", highlight=False)

    eval_app = subgroup(app, "eval", "Evaluate a stage against the paper's metrics.")

    @eval_app.command("tracking")
    def eval_tracking(
        run_dir: Path = typer.Argument(..., help="Run folder (tracked with `hoigen track`, or not yet)."),
        frames: str | None = typer.Option(None, "--frames", help="Clip START:END (default: the checkpoint's)."),
        as_json: bool = typer.Option(False, "--json", help="Print the reports as JSON."),
    ) -> None:
        """E_h, E_o, falls and goals of the PPO policy and of the PD-only baseline on the same clip."""
        import json

        from hoigen.physics.run import evaluate

        _check_physics_extra()
        with console.status("simulating…"):
            rows = evaluate(run_dir, frames=frames)
        if as_json:
            console.print_json(json.dumps(rows))
            return
        console.print(_table(rows, f"tracking of {run_dir} (frames {rows[0]['frames'][0]}-{rows[0]['frames'][1]})"))
