"""`hoigen train MODEL` (the four motion diffusion models on a feature cache, torchrun-ready) and
`hoigen models` (the shipped checkpoints and how they were made)."""

from __future__ import annotations

import shlex
import time
from pathlib import Path

import typer

from hoigen.commands.common import console, seed_option
from hoigen.usertext import for_console


def _command_line(model: str, data: Path, out: Path, options: dict) -> str:
    """The training command with every setting spelled out, as a user would retype it."""
    words = ["hoigen", "train", model, "--data", str(data), "--out", str(out)]
    for name, value in options.items():
        if isinstance(value, bool):
            words += [f"--{name}"] if value else []
        elif value is not None:
            words += [f"--{name}", str(value)]
    return shlex.join(words)


def _progress_bar():
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("loss {task.fields[loss]}"), TextColumn("val {task.fields[val]}"),
                    TextColumn("{task.fields[rate]} steps/s"), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=console, transient=False)


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_cmd(
        model: str = typer.Argument(..., help="coarse, refine, finger or nav."),
        data: Path = typer.Option(..., "--data", help="Feature cache folder (`hoigen data features`)."),
        out: Path = typer.Option(..., "--out", help="Checkpoint folder (config.json, model.safetensors, state/)."),
        steps: int = typer.Option(20000, "--steps", min=1, help="Optimizer steps in all."),
        batch_size: int = typer.Option(32, "--batch-size", min=1, help="Windows per step over all processes."),
        lr: float = typer.Option(1e-4, "--lr", min=0.0, help="Adam learning rate (after a linear warm-up)."),
        warmup: int = typer.Option(200, "--warmup", min=0, help="Warm-up steps."),
        val_every: int = typer.Option(500, "--val-every", min=1, help="Validation loss every N steps."),
        checkpoint_every: int = typer.Option(1000, "--checkpoint-every", min=1, help="Checkpoint every N steps."),
        d_model: int = typer.Option(128, "--d-model", min=8, help="Transformer width."),
        layers: int = typer.Option(4, "--layers", min=1, help="Transformer layers."),
        heads: int = typer.Option(4, "--heads", min=1, help="Attention heads."),
        velocity_weight: float = typer.Option(1.0, "--velocity-weight", min=0.0,
                                              help="Weight of the L1 loss on frame-to-frame differences of x0."),
        foot_weight: float = typer.Option(0.0, "--foot-weight", min=0.0,
                                          help="Weight of the planted feet's slide (metres per frame; models with "
                                               "feet: coarse, refine, nav)."),
        interpolate_known: bool = typer.Option(True, "--interpolate-known/--sparse-known",
                                               help="Give the network the known entries interpolated over time (and "
                                                    "predict x0 as that plus its output), or only on their frames."),
        save_dtype: str = typer.Option("float32", "--save-dtype", help="Weights of model.safetensors: float32 or float16."),
        device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (torchrun: one GPU per process)."),
        threads: int | None = typer.Option(None, "--threads", min=1, help="torch CPU threads per process."),
        seed: int = seed_option("Seed of the weights, batches and noise."),
        resume: bool = typer.Option(False, "--resume", help="Continue the run saved in --out."),
        force: bool = typer.Option(False, "--force", help="Start again in an --out that holds a model."),
    ) -> None:
        """Train a motion diffusion model; the same command under `torchrun --nproc-per-node N -m hoigen.cli`
        trains with N processes (gloo on CPU, NCCL on GPUs)."""
        import torch

        from hoigen.diffusion.models import spec
        from hoigen.diffusion.trainer import TrainConfig, train
        from hoigen.errors import HoigenError

        spec(model)
        if device not in ("auto", "cpu", "cuda"):
            raise HoigenError(f"--device must be auto, cpu or cuda, not {device!r}.")
        if d_model % heads:
            raise HoigenError(f"--d-model {d_model} does not split into {heads} heads; pick a multiple of --heads.")
        if threads:
            torch.set_num_threads(threads)
        cfg = TrainConfig(model=model, steps=steps, batch_size=batch_size, lr=lr, warmup_steps=warmup,
                          val_every=val_every, checkpoint_every=checkpoint_every, seed=seed, d_model=d_model,
                          layers=layers, heads=heads, save_dtype=save_dtype, velocity_weight=velocity_weight,
                          foot_weight=foot_weight,
                          known_interpolation=interpolate_known, residual_on_known=interpolate_known)
        import os

        main = int(os.environ.get("RANK", "0")) == 0
        t0 = time.perf_counter()
        with _progress_bar() as bar:
            task = bar.add_task(model, total=steps, loss="-", val="-", rate="-", visible=main)

            def progress(e: dict) -> None:
                rate = (e["step"] - e["first_step"]) / max(1e-9, e["elapsed_s"])
                fields = {"loss": f"{e['loss']:.4f}", "rate": f"{rate:.2f}"}
                if "val_loss" in e:
                    fields["val"] = f"{e['val_loss']:.4f}"
                    if not console.is_terminal:  # a log file: one line per validation
                        console.print(f"step {e['step']}/{e['steps']} loss {e['loss']:.4f} val {e['val_loss']:.4f} "
                                      f"{rate:.2f} steps/s", highlight=False)
                bar.update(task, completed=e["step"], **fields)

            options = {"steps": steps, "batch-size": batch_size, "lr": lr, "warmup": warmup, "val-every": val_every,
                       "checkpoint-every": checkpoint_every, "d-model": d_model, "layers": layers, "heads": heads,
                       "velocity-weight": velocity_weight, "foot-weight": foot_weight, "sparse-known": not interpolate_known,
                       "save-dtype": save_dtype, "seed": seed, "threads": threads}
            doc = train(cfg, data, out, resume=resume, force=force, device=device,
                        command=_command_line(model, data, out, options),
                        progress=progress if main else None)
        if main:
            val = doc.get("val_loss")
            console.print(f"wrote {for_console(out)}: {model} after {doc['steps']} steps, validation loss "
                          f"{'-' if val is None else f'{val:.4f}'}, {doc['size_bytes'] / 2**20:.1f} MB, "
                          f"{time.perf_counter() - t0:.0f} s", highlight=False)

    @app.command("models")
    def models_cmd(
        folders: list[Path] | None = typer.Argument(None, help="Checkpoint folders to show (default: the shipped models)."),
        as_json: bool = typer.Option(False, "--json", help="Print the configs as JSON."),
    ) -> None:
        """The motion models: training data, steps, validation loss, size and the command that made them."""
        import json

        from rich.table import Table

        from hoigen.diffusion.api import shipped_models
        from hoigen.diffusion.checkpoint import read_config

        found = {str(f): Path(f) for f in folders} if folders else {k: v for k, v in shipped_models().items()}
        docs = {name: read_config(folder) for name, folder in found.items()}
        if as_json:
            typer.echo(json.dumps(docs, indent=1))
            return
        if not docs:
            console.print("no motion models shipped; train one with `hoigen train`.")
            return
        t = Table("model", "what", "training data", "steps", "val loss", "size", "trained")
        for name, d in docs.items():
            data = d.get("data", {})
            seqs = data.get("corpus_sequences") or {}
            win = data.get("windows") or {}
            source = (f"{sum(seqs.values())} sequences (corpus seed {data.get('corpus_seed')}), "
                      f"{win.get('train', '?')} train / {win.get('val', '?')} val windows")
            val = d.get("val_loss")
            took = d.get("train_seconds")
            t.add_row(for_console(name), for_console(d.get("spec", {}).get("title", d["model"])), for_console(source),
                      str(d.get("steps")), "-" if val is None else f"{val:.4f}",
                      f"{d.get('size_bytes', 0) / 2**20:.1f} MB",
                      "-" if took is None else f"{took / 60:.0f} min, {d.get('processes', 1)} proc. {d.get('device', '')}")
        console.print(t)
        for name, d in docs.items():
            console.print(f"[bold]{for_console(name)}[/]: {for_console(d.get('command') or '-', None)}", highlight=False,
                          soft_wrap=True)
