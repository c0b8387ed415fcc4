"""The feature cache (`hoigen data features`) and the seeded Datasets / DataLoaders over it."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from hoigen.data.cache import MANIFEST, build_feature_cache
from hoigen.data.dataset import FeatureDataset, make_loader
from hoigen.data.features import (
    compute_stats,
    interaction_features,
    navigation_features,
)
from hoigen.data.sequence import DataError
from hoigen.data.windows import windows
from hoigen.errors import OutputExistsError


@pytest.fixture(scope="module")
def mini_corpus(small_corpus, tmp_path_factory):
    """The first interaction (with its finger clips) and the first walk of the shared corpus,
    every sequence put in the training split so that each model has training windows."""
    index = json.loads((small_corpus / "index.json").read_text())
    inter = next(e["index"] for e in index["sequences"] if e["kind"] == "interaction")
    walk = next(e["index"] for e in index["sequences"] if e["kind"] == "locomotion")
    d = tmp_path_factory.mktemp("mini")
    keep = [e for e in index["sequences"] if e["index"] in (inter, walk)]
    for e in keep:
        os.symlink(small_corpus / e["file"], d / e["file"])
    index["sequences"] = keep
    index["splits"]["members"] = {"train": [inter, walk], "val": [], "test": [], "test_unseen": []}
    (d / "index.json").write_text(json.dumps(index))
    return d


@pytest.fixture(scope="module")
def cache(mini_corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cache") / "features"
    return out, build_feature_cache(mini_corpus, out, workers=1)


def test_cache_holds_every_model_with_train_statistics(mini_corpus, cache):
    out, m = cache
    assert json.loads((out / MANIFEST).read_text())["windows"] == m["windows"]
    for model in ("interaction", "refine", "finger", "navigation"):
        assert m["windows"][model]["train"] > 0
        assert (out / f"{model}_stats.npz").is_file() and (out / f"{model}_stats.json").is_file()
    with np.load(out / "interaction.npz") as d:
        np.testing.assert_allclose(np.load(out / "interaction_stats.npz")["mean"],
                                   compute_stats("interaction", d["features"], d["mask"]).mean, rtol=1e-6)
        assert d["bps"].shape[1:] == (1024, 3) and d["refine_extra"].shape[-1] == 22
    assert m["bps"]["computed"] == m["bps"]["entries"] > 0 and m["bytes"] > 0


def test_cached_features_are_those_of_the_windows(mini_corpus, cache, corpus_sequences):
    out, _ = cache
    ds = FeatureDataset(out, "interaction", normalize=False)
    seq = next(s for s in corpus_sequences if s.name == str(ds.sequence[0]))
    w = windows(seq)
    assert len(ds) == len(w)
    np.testing.assert_allclose(ds.x[1], interaction_features(w[1].seq), atol=1e-5)
    texts = json.loads((out / "texts.json").read_text())
    assert texts[int(ds.text_index[0])] == seq.text
    nav = FeatureDataset(out, "navigation", normalize=False)
    walk = next(s for s in corpus_sequences if s.name == str(nav.sequence[-1]))
    np.testing.assert_allclose(nav.x[-1], navigation_features(windows(walk)[-1].seq), atol=1e-5)


def test_second_run_computes_no_bps_and_writes_the_same(mini_corpus, cache):
    out, first = cache
    before = np.load(out / "refine_stats.npz")["mean"]
    again = build_feature_cache(mini_corpus, out, workers=1)
    assert again["bps"]["computed"] == 0 and again["bps"]["entries"] == first["bps"]["entries"]
    np.testing.assert_array_equal(np.load(out / "refine_stats.npz")["mean"], before)


def test_same_seed_same_batches(cache):
    out, _ = cache

    def batches(seed, workers=0):
        return [b for b in make_loader(out, "refine", batch_size=3, seed=seed, workers=workers)]

    a, b, c = batches(0), batches(0, workers=1), batches(1)
    assert len(a) == len(b) > 1
    for x, y in zip(a, b):
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    assert not all(np.array_equal(x["x"], y["x"]) for x, y in zip(a, c))
    batch = a[0]
    assert batch["x"].shape[1:] == (120, 236) and batch["mask"].shape[1:] == (120,)
    assert batch["bps"].shape[1:] == (1024, 3) and batch["text"].shape[1:] == (384,)


def test_finger_and_navigation_batches(cache):
    out, _ = cache
    f = next(iter(make_loader(out, "finger", batch_size=2)))
    assert f["x"].shape[1:] == (31, 90) and f["hand_distances"].shape[1:] == (31, 100)
    assert f["hand_bps"].shape[1:] == (31, 256, 3)
    n = next(iter(make_loader(out, "navigation", batch_size=2)))
    assert n["waypoints"].shape[1:] == (4, 4)


def test_grasp_frame_has_a_hand_point_on_the_object(cache):
    out, _ = cache
    ds = FeatureDataset(out, "finger")
    approach = [i for i, s in enumerate(ds.sequence) if str(s).endswith("_approach")]
    last = ds.conditions["hand_distances"][approach[0], 30]  # the grasp frame closes the clip
    first = ds.conditions["hand_distances"][approach[0], 0]
    assert last.min() < 0.01 < first.min()


def test_bad_cache_and_output_folders(cache, mini_corpus, tmp_path):
    out, _ = cache
    with pytest.raises(DataError, match="is not a feature cache"):
        FeatureDataset(tmp_path, "finger")
    with pytest.raises(DataError, match="unknown model 'coarse'"):
        FeatureDataset(out, "coarse")
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(OutputExistsError, match="holds files but no manifest.json"):
        build_feature_cache(mini_corpus, tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["mine.txt"]


def test_cli_prints_what_it_wrote_and_refuses_a_bad_corpus(mini_corpus, cache, tmp_path):
    import shutil

    shutil.copytree(cache[0], tmp_path / "f")  # a warm cache: the command recomputes no BPS and no text
    env = {**os.environ, "COLUMNS": "300", "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    run = lambda *a: subprocess.run([sys.executable, "-c", "from hoigen.cli import main; main()", *a],
                                    capture_output=True, text=True, env=env, timeout=300)
    r = run("data", "features", str(tmp_path / "missing"))
    assert r.returncode == 2 and "missing is not a folder" in r.stdout + r.stderr
    r = run("data", "features", str(mini_corpus), "--out", str(tmp_path / "f"))
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "interaction" in r.stdout and "MB" in r.stdout
    assert "(0 computed)" in r.stdout
