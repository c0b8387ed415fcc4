"""Training: a tiny denoiser overfits a tiny set, resume repeats the uninterrupted loss curve,
2-process gloo DDP makes the single-process update, checkpoints load or fail in one sentence."""

import json
import os
import socket

import numpy as np
import pytest
import torch

from hoigen.cli import run
from hoigen.diffusion import checkpoint as ck
from hoigen.diffusion.api import load
from hoigen.diffusion.denoiser import Denoiser, DenoiserConfig
from hoigen.diffusion.schedule import NoiseSchedule, l1_loss
from hoigen.diffusion.trainer import TrainConfig, train

TINY = {"d_model": 32, "layers": 1, "heads": 2, "ff_mult": 2, "warmup_steps": 0, "ema_after": 0, "val_windows": 2}


def _weights(folder):
    from safetensors.torch import load_file

    return {k: v for k, v in load_file(str(folder / ck.STATE_DIR / ck.STATE_WEIGHTS)).items() if k.startswith("model.")}


def test_a_tiny_denoiser_overfits_a_tiny_set():
    """x0 / L1 objective on the cosine schedule: the loss at fixed timesteps and noise falls >= 10x."""
    torch.manual_seed(0)
    L, D = 16, 6
    tt = torch.linspace(0, 1, L)[None, :, None]
    k = torch.arange(1, D + 1)
    x0 = torch.cat([torch.sin(6.28 * tt * k / 3 + 0.5), torch.cos(6.28 * tt * k / 4)])  # two windows (2, L, D)
    mask = torch.zeros_like(x0)
    mask[:, 0] = 1.0  # the first frame tells the windows apart
    net = Denoiser(DenoiserConfig(x_dim=D, frames=L, d_model=32, layers=2, heads=2))
    schedule, opt = NoiseSchedule(), torch.optim.Adam(net.parameters(), 2e-3)
    g = torch.Generator().manual_seed(1)
    t_eval, n_eval = torch.randint(0, 1000, (64,), generator=g), torch.randn(64, L, D, generator=g)
    x_eval, m_eval = x0.repeat(32, 1, 1), mask.repeat(32, 1, 1)

    def loss_of(x, m, t, n):
        return l1_loss(net(schedule.add_noise(x, n, t), t, x, m), x)

    with torch.no_grad():
        before = float(loss_of(x_eval, m_eval, t_eval, n_eval))
    for _ in range(200):
        loss = loss_of(x0.repeat(8, 1, 1), mask.repeat(8, 1, 1), torch.randint(0, 1000, (16,), generator=g),
                       torch.randn(16, L, D, generator=g))
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = float(loss_of(x_eval, m_eval, t_eval, n_eval))
    assert before / after >= 10.0, (before, after)


def test_resume_continues_the_loss_curve_exactly(tiny_cache, tmp_path):
    cfg = TrainConfig(model="refine", steps=6, batch_size=4, lr=1e-3, val_every=3, checkpoint_every=3, **TINY)
    whole = train(cfg, tiny_cache, tmp_path / "whole")
    train(cfg, tiny_cache, tmp_path / "cut", stop_after=3)  # interrupted after the step-3 checkpoint
    assert json.loads((tmp_path / "cut" / ck.STATE_DIR / ck.STATE_FILE).read_text())["step"] == 3
    resumed = train(cfg, tiny_cache, tmp_path / "cut", resume=True)
    curve = lambda d: json.loads((d / ck.STATE_DIR / ck.STATE_FILE).read_text())["history"]
    assert curve(tmp_path / "cut") == curve(tmp_path / "whole") and len(curve(tmp_path / "whole")) == 6
    assert resumed["val_loss"] == whole["val_loss"]
    a, b = _weights(tmp_path / "whole"), _weights(tmp_path / "cut")
    assert all(torch.equal(a[k], b[k]) for k in a)


def _ddp_worker(rank, world, port, cache, out, cfg):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    train(cfg, cache, out, device="cpu")
    import torch.distributed as dist

    dist.destroy_process_group()


def test_two_gloo_processes_make_the_single_process_update(tiny_cache, tmp_path):
    import torch.multiprocessing as mp

    cfg = TrainConfig(model="coarse", steps=3, batch_size=4, lr=1e-3, val_every=3, checkpoint_every=3, **TINY)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mp.start_processes(_ddp_worker, args=(2, port, str(tiny_cache), str(tmp_path / "ddp"), cfg), nprocs=2,
                       start_method="spawn", join=True)
    train(cfg, tiny_cache, tmp_path / "one")
    doc = json.loads((tmp_path / "ddp" / ck.CONFIG_FILE).read_text())
    assert doc["processes"] == 2 and doc["steps"] == 3
    a, b = _weights(tmp_path / "ddp"), _weights(tmp_path / "one")
    # 1e-4: Adam turns the float noise of gradients that are zero in exact arithmetic (attention key
    # biases) into ~1e-5 steps; a DDP that did not average would be off by the 1e-3 step size
    bad = {k: float((a[k] - b[k]).abs().max()) for k in a if not torch.allclose(a[k], b[k], atol=1e-4)}
    assert not bad, bad
    curve = lambda d: [v for _, v in json.loads((d / ck.STATE_DIR / ck.STATE_FILE).read_text())["history"]]
    np.testing.assert_allclose(curve(tmp_path / "ddp"), curve(tmp_path / "one"), rtol=1e-5)


@pytest.fixture(scope="module")
def trained(tiny_cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt") / "finger"
    code = run(["train", "finger", "--data", str(tiny_cache), "--out", str(out), "--steps", "2", "--batch-size", "2",
                "--d-model", "16", "--layers", "1", "--heads", "2", "--val-every", "1", "--checkpoint-every", "2"])
    assert code == 0
    return out


def test_train_writes_a_model_folder_that_loads_and_samples(trained, tiny_cache, capsys):
    doc = json.loads((trained / ck.CONFIG_FILE).read_text())
    assert doc["model"] == "finger" and doc["steps"] == 2 and doc["command"].startswith("hoigen train finger")
    assert doc["data"]["windows"] == {"train": 6, "val": 2} and doc["val_loss"] is not None
    assert run(["train", "finger", "--data", str(tiny_cache), "--out", str(trained), "--steps", "2"]) == 2
    assert "--resume" in capsys.readouterr().err  # an existing model is never overwritten without --force
    model = load(trained)
    with np.load(tiny_cache / "finger.npz") as d:
        known, cond = d["features"][0], (d["hand_distances"][0], d["hand_bps"][0].astype(np.float32))
    x = model.sample(known, frame_cond=cond, steps=10, seed=1)
    assert x.shape == (1, 31, 90)
    np.testing.assert_array_equal(x[0, [0, 30]], known[[0, 30]])  # start and end finger poses, exactly
    assert run(["models", str(trained)]) == 0


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(ck.STATE_DIR))
    return dst


def test_a_checkpoint_missing_a_tensor_is_one_clear_sentence(trained, tmp_path):
    from safetensors.torch import load_file, save_file

    bad = _copy(trained, tmp_path / "bad")
    tensors = load_file(str(bad / ck.WEIGHTS_FILE))
    tensors.pop("denoiser.out.1.weight")
    save_file(tensors, str(bad / ck.WEIGHTS_FILE))
    with pytest.raises(ck.CheckpointError) as e:
        load(bad)
    msg = str(e.value)
    assert "'out.1.weight'" in msg and "retrain" in msg and msg.count(". ") == 0 and "\n" not in msg


def test_a_checkpoint_with_a_mismatched_tensor_is_one_clear_sentence(trained, tmp_path):
    bad = _copy(trained, tmp_path / "wide")
    doc = json.loads((bad / ck.CONFIG_FILE).read_text())
    doc["denoiser"]["d_model"] = 32
    (bad / ck.CONFIG_FILE).write_text(json.dumps(doc))
    with pytest.raises(ck.CheckpointError, match=r"has shape \(.*\) but .* needs \(.*\); .*retrain"):
        load(bad)
    with pytest.raises(ck.CheckpointError, match="neither a shipped motion model"):
        load(tmp_path / "nowhere")


def test_the_four_shipped_models_load_and_meet_their_known_entries():
    """Every shipped checkpoint (coarse, refine, finger, nav) is at most 8 MB, records the
    command that made it, loads without unpickling and samples under its conditions."""
    from hoigen.diffusion.api import shipped_models

    ships = shipped_models()
    assert set(ships) == {"coarse", "refine", "finger", "nav"}
    rng = np.random.default_rng(0)
    for name, folder in ships.items():
        doc = json.loads((folder / ck.CONFIG_FILE).read_text())
        assert (folder / ck.WEIGHTS_FILE).stat().st_size <= 8 * 2**20
        assert doc["command"].startswith(f"hoigen train {name}") and doc["steps"] > 0
        model = load(name)
        L, D = model.spec.frames, model.denoiser.config.x_dim
        known = model.stats.denormalize(torch.as_tensor(rng.normal(size=(1, L, D)) * 0.1, dtype=torch.float32)).numpy()
        geo = np.zeros(model.denoiser.config.geometry_dim, np.float32) if model.spec.geometry else None
        fc = np.zeros((L, model.denoiser.config.frame_cond_dim), np.float32) if model.spec.frame_cond_dim else None
        x = model.sample(known, geometry=geo, frame_cond=fc, steps=10, seed=0)
        m = model.known_mask(known).numpy() > 0.5
        assert x.shape == (1, L, D) and np.isfinite(x).all()
        np.testing.assert_array_equal(x[m], np.broadcast_to(known, x.shape)[m])


def test_a_run_saved_before_a_setting_existed_resumes_with_its_default():
    """Configs saved before `foot_weight` existed read as 0 (the default): they resume with the
    same settings; a different weight is a different run."""
    cfg = TrainConfig(model="nav", steps=6)
    saved = cfg.to_json()
    del saved["foot_weight"]
    assert cfg.same_run(saved) == []
    assert TrainConfig(model="nav", steps=6, foot_weight=10.0).same_run(saved) == ["foot_weight"]
