"""Training one motion model on a feature cache (`hoigen data features`): the x0 / L1 objective
on the cosine schedule, Adam, EMA (ema-pytorch), periodic validation, checkpoints, exact resume
and torchrun DDP (gloo on CPU, NCCL on GPUs) with the same call.

Every step's randomness is a function of (seed, step): the batch is a slice of a seeded
permutation per epoch, the timesteps and noise come from a generator seeded by the step, and
the global batch is split across ranks. So a resumed run repeats the uninterrupted one's loss
curve, and N processes compute the same update as one process on the whole batch.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from hoigen.diffusion import checkpoint as ck
from hoigen.diffusion.denoiser import Denoiser
from hoigen.diffusion.models import extra_loss, spec
from hoigen.diffusion.schedule import TRAIN_STEPS, NoiseSchedule, l1_loss
from hoigen.errors import HoigenError, OutputExistsError

VAL_SEED = 20240601  # validation noise and timesteps: the same every time
_SEED_STRIDE = 1_000_003


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. Sizes are the denoiser's; steps, batch and lr the optimizer's."""

    model: str
    steps: int = 20000
    batch_size: int = 32
    lr: float = 1e-4  # the paper's Adam learning rate
    warmup_steps: int = 200
    grad_clip: float = 1.0
    velocity_weight: float = 1.0  # L1 on the frame-to-frame differences of x0 too (MDM's velocity loss)
    foot_weight: float = 0.0  # x the planted feet's slide in metres per frame (models.foot_slide_loss)
    ema_beta: float = 0.995
    ema_after: int = 100  # EMA starts copying after this many steps (ema-pytorch's warm-up follows)
    val_every: int = 500
    val_windows: int = 128
    checkpoint_every: int = 1000
    seed: int = 0
    d_model: int = 128
    layers: int = 4
    heads: int = 4
    ff_mult: int = 2
    dropout: float = 0.0  # dropout's random masks cost ~15 % of a CPU step; the noise regularizes
    known_interpolation: bool = True  # the network reads known entries interpolated over time
    residual_on_known: bool = True  # and predicts x0 as that interpolation plus its output
    save_dtype: str = "float32"

    def sizes(self) -> dict:
        return {"d_model": self.d_model, "layers": self.layers, "heads": self.heads, "ff_mult": self.ff_mult,
                "dropout": self.dropout, "known_interpolation": self.known_interpolation,
                "residual_on_known": self.residual_on_known}

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def same_run(self, other: dict) -> list[str]:
        """The settings that differ from a saved run's (steps and checkpoint cadence may change)."""
        free = {"steps", "val_every", "checkpoint_every", "save_dtype", "val_windows"}
        mine = self.to_json()
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        return [k for k in mine if k not in free and other.get(k, defaults[k]) != mine[k]]


@dataclasses.dataclass
class Dist:
    rank: int = 0
    world: int = 1
    device: torch.device = dataclasses.field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str = "auto") -> Dist:
    """Join the torchrun process group when WORLD_SIZE > 1 (NCCL with CUDA, gloo on CPU)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    use_cuda = device == "cuda" or (device == "auto" and torch.cuda.is_available())
    if device == "cuda" and not torch.cuda.is_available():
        raise HoigenError("--device cuda was asked for but torch sees no CUDA device; use --device cpu.")
    if world <= 1:
        return Dist(0, 1, torch.device("cuda" if use_cuda else "cpu"))
    import torch.distributed as dist

    local = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    if use_cuda:
        torch.cuda.set_device(local)
    return Dist(dist.get_rank(), dist.get_world_size(), torch.device(f"cuda:{local}" if use_cuda else "cpu"))


class BatchSampler:
    """Global batch indices of step s: consecutive slices of one seeded permutation per epoch."""

    def __init__(self, n: int, batch_size: int, seed: int):
        self.n, self.batch_size, self.seed = n, batch_size, seed
        self._perms: dict[int, np.ndarray] = {}

    def _perm(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            g = torch.Generator().manual_seed(self.seed * _SEED_STRIDE + epoch)
            self._perms = {e: p for e, p in self._perms.items() if e >= epoch - 1}  # a batch spans <= 2 epochs
            self._perms[epoch] = torch.randperm(self.n, generator=g).numpy()
        return self._perms[epoch]

    def indices(self, step: int) -> np.ndarray:
        q = np.arange(step * self.batch_size, (step + 1) * self.batch_size)
        return np.array([self._perm(int(i // self.n))[int(i % self.n)] for i in q])


def batch_of(ds, idx: np.ndarray, device) -> dict:
    """A batch dict (like the DataLoader's) of dataset `ds` (a FeatureDataset) rows `idx`."""
    t = ds.text_index[idx]
    dim = ds.texts.shape[1] if ds.texts.ndim == 2 else 0
    text = np.zeros((len(idx), dim), np.float32)
    if dim:
        ok = t >= 0
        text[ok] = ds.texts[t[ok]]
    out = {"x": torch.from_numpy(ds.x[idx]), "mask": torch.from_numpy(ds.mask[idx]), "text": torch.from_numpy(text)}
    for k, v in ds.conditions.items():
        out[k] = torch.from_numpy(v[idx])
    return {k: v.to(device) for k, v in out.items()}


def diffusion_step_loss(net, model_spec, batch: dict, stats, t: torch.Tensor, noise: torch.Tensor,
                        schedule: NoiseSchedule, velocity_weight: float = 0.0, foot_weight: float = 0.0
                        ) -> torch.Tensor:
    """The training loss of one batch at timesteps t (B,) with noise (B, L, D): L1 on x0, plus
    `velocity_weight` x L1 on its frame-to-frame differences, plus RefineNet's relative loss and
    `foot_weight` x the foot-slide loss (models.extra_loss)."""
    cond = model_spec.conditions(batch, stats)
    x0 = batch["x"]
    x_t = schedule.add_noise(x0, noise, t)
    pred = net(x_t, t, **cond.model_kwargs(net))
    loss = l1_loss(pred, x0)
    if velocity_weight:
        loss = loss + velocity_weight * l1_loss(pred.diff(dim=1), x0.diff(dim=1))
    more = extra_loss(model_spec, pred, batch, stats, foot_weight)
    return loss if more is None else loss + more


def step_noise(seed: int, step: int, shape: tuple, device) -> tuple[torch.Tensor, torch.Tensor]:
    """Timesteps (B,) and noise (B, L, D) of a global batch at `step`."""
    g = torch.Generator().manual_seed(seed * _SEED_STRIDE + step + 7)
    t = torch.randint(0, TRAIN_STEPS, (shape[0],), generator=g)
    noise = torch.randn(shape, generator=g)
    return t.to(device), noise.to(device)


@torch.no_grad()
def validation_loss(net, model_spec, ds, stats, schedule, windows: int, batch_size: int, device,
                    velocity_weight: float = 0.0, foot_weight: float = 0.0) -> float:
    """Mean loss of up to `windows` validation windows at fixed timesteps and noise."""
    n = min(len(ds), windows)
    if n == 0:
        return float("nan")
    g = torch.Generator().manual_seed(VAL_SEED)
    t_all = torch.randint(0, TRAIN_STEPS, (n,), generator=g)
    noise_all = torch.randn((n, *ds.x.shape[1:]), generator=g)
    was = net.training
    net.eval()
    total = 0.0
    for a in range(0, n, batch_size):
        idx = np.arange(a, min(n, a + batch_size))
        b = batch_of(ds, idx, device)
        loss = diffusion_step_loss(net, model_spec, b, stats, t_all[idx].to(device), noise_all[idx].to(device), schedule,
                                   velocity_weight, foot_weight)
        total += float(loss) * len(idx)
    net.train(was)
    return total / n


def _lr_at(cfg: TrainConfig, step: int) -> float:
    return cfg.lr * min(1.0, (step + 1) / max(1, cfg.warmup_steps))


def _data_doc(data_dir: Path, ds) -> dict:
    m = ds.manifest
    members = m.get("splits", {}).get("members", {})
    return {"cache": str(Path(data_dir).resolve()), "corpus": m.get("corpus"), "corpus_seed": m.get("corpus_seed"),
            "corpus_sequences": {s: len(v) for s, v in members.items()}, "features": ds.model,
            "windows": m.get("windows", {}).get(ds.model), "text_encoder": m.get("text_encoder")}


def train(cfg: TrainConfig, data_dir: str | os.PathLike, out: str | os.PathLike, resume: bool = False,
          force: bool = False, device: str = "auto", command: str | None = None,
          progress: Callable[[dict], None] | None = None, stop_after: int | None = None) -> dict:
    """Train `cfg.model` on the feature cache `data_dir` into the folder `out`; returns the
    final config document. `progress(event)` is called on rank 0 after every step with
    {"step", "steps", "loss", "first_step" (where this call began), "elapsed_s" (since then),
    "val_loss" (when computed), "checkpoint" (when written)}.
    stop_after: end after this many steps of this call (an interruption, for tests)."""
    from ema_pytorch import EMA

    from hoigen.data.dataset import FeatureDataset

    model_spec = spec(cfg.model)
    out = Path(out)
    dist = init_distributed(device)
    if cfg.batch_size % dist.world:
        raise HoigenError(f"--batch-size {cfg.batch_size} does not split over {dist.world} processes; pick a multiple "
                          f"of {dist.world}.")
    if cfg.save_dtype not in ("float32", "float16"):
        raise HoigenError(f"--save-dtype must be float32 or float16, not {cfg.save_dtype!r}.")
    if not resume and (ck.has_train_state(out) or (out / ck.CONFIG_FILE).is_file()) and not force:
        raise OutputExistsError(f"{out} already holds a trained model; pass --resume to continue it or --force to "
                                "start again there.")
    if resume and not ck.has_train_state(out):
        raise HoigenError(f"{out} holds no training state to resume ({ck.STATE_DIR}/{ck.STATE_FILE}); run without "
                          "--resume to start training there.")
    ds = FeatureDataset(data_dir, model_spec.features, "train")
    if len(ds) == 0:
        raise HoigenError(f"{data_dir} has no training windows for the {cfg.model} model; make a larger corpus.")
    if ds.x.shape[1] != model_spec.frames:
        raise HoigenError(f"{data_dir} has {ds.x.shape[1]}-frame {model_spec.features} windows but {cfg.model} takes "
                          f"{model_spec.frames}; rebuild the cache with this version's `hoigen data features`.")
    val = FeatureDataset(data_dir, model_spec.features, "val")
    stats = ck.TensorStats.of(ds.stats).to(dist.device)
    if model_spec.text and ds.texts.ndim == 2 and ds.texts.shape[1] not in (0, model_spec.denoiser_config().text_dim):
        raise HoigenError(f"{data_dir} holds {ds.texts.shape[1]}-d text embeddings but {cfg.model} takes "
                          f"{model_spec.denoiser_config().text_dim}-d MiniLM ones; rebuild it with --text-encoder minilm.")

    torch.manual_seed(cfg.seed)
    net = Denoiser(model_spec.denoiser_config(**cfg.sizes())).to(dist.device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    ema = EMA(net, beta=cfg.ema_beta, update_after_step=cfg.ema_after, update_every=1, include_online_model=False)
    schedule = NoiseSchedule()
    history: list[list[float]] = []
    val_history: list[list[float]] = []
    start = 0
    if resume:
        doc = ck.load_train_state(out, net, opt, ema)
        bad = cfg.same_run(doc.get("train", {}))
        if bad:
            raise HoigenError(f"--resume with {bad[0]} different from the saved run's ({doc['train'][bad[0]]}); resume "
                              "with the saved settings or start again with --force.")
        start, history, val_history = int(doc["step"]), doc.get("history", []), doc.get("val_history", [])
        history, val_history = history[:start], [v for v in val_history if v[0] <= start]
    ddp = net
    if dist.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        ddp = DistributedDataParallel(net, device_ids=[dist.device.index] if dist.device.type == "cuda" else None)
    sampler = BatchSampler(len(ds), cfg.batch_size, cfg.seed)
    per_rank = cfg.batch_size // dist.world
    data = _data_doc(Path(data_dir), ds)
    shape = (cfg.batch_size, *ds.x.shape[1:])
    t_start = time.perf_counter()
    last_val = val_history[-1][1] if val_history else None

    def save(step: int) -> None:
        ema_net = ema.ema_model
        doc = {"denoiser": net.config.to_json(), "train": cfg.to_json(), "data": data, "steps": step,
               "val_loss": last_val, "train_loss": float(np.mean([h[1] for h in history[-100:]])) if history else None,
               "command": command, "processes": dist.world, "device": dist.device.type,
               "train_seconds": round(train_seconds + time.perf_counter() - t_start, 1),
               "spec": {"features": model_spec.features, "frames": model_spec.frames, "title": model_spec.title}}
        ck.save_model(out, cfg.model, ema_net, stats.to("cpu"), doc, dtype=cfg.save_dtype)
        ck.save_train_state(out, net, opt, ema, {**doc, "step": step, "history": history, "val_history": val_history})

    train_seconds = 0.0
    if resume:
        train_seconds = float(doc.get("train_seconds", 0.0))
    end = cfg.steps if stop_after is None else min(cfg.steps, start + stop_after)
    net.train()
    for step in range(start, end):
        for g in opt.param_groups:
            g["lr"] = _lr_at(cfg, step)
        idx = sampler.indices(step)
        t, noise = step_noise(cfg.seed, step, shape, dist.device)
        mine = slice(dist.rank * per_rank, (dist.rank + 1) * per_rank)
        batch = batch_of(ds, idx[mine], dist.device)
        torch.manual_seed(cfg.seed * _SEED_STRIDE + step * 131 + dist.rank)  # dropout
        loss = diffusion_step_loss(ddp, model_spec, batch, stats, t[mine], noise[mine], schedule, cfg.velocity_weight,
                                   cfg.foot_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip:
            torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        ema.update()
        value = loss.detach()
        if dist.world > 1:
            import torch.distributed as tdist

            tdist.all_reduce(value)
            value = value / dist.world
        value = float(value)
        if not math.isfinite(value):
            raise HoigenError(f"the {cfg.model} training loss became {value} at step {step + 1}; lower --lr.")
        history.append([step + 1, value])
        event = {"step": step + 1, "steps": cfg.steps, "loss": value, "first_step": start,
                 "elapsed_s": time.perf_counter() - t_start}
        done = step + 1
        if dist.main and (done % cfg.val_every == 0 or done == cfg.steps) and len(val):
            last_val = validation_loss(ema.ema_model, model_spec, val, stats, schedule, cfg.val_windows,
                                       per_rank * dist.world, dist.device, cfg.velocity_weight, cfg.foot_weight)
            val_history.append([done, last_val])
            event["val_loss"] = last_val
        if done % cfg.checkpoint_every == 0 or done == end:
            if dist.main:
                save(done)
                event["checkpoint"] = str(out)
            if dist.world > 1:
                import torch.distributed as tdist

                tdist.barrier()
        if dist.main and progress:
            progress(event)
    final = ck.read_config(out) if dist.main else {}
    return final
