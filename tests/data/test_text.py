"""Text encoding: the bundled MiniLM embeddings, cached per string on disk."""

import numpy as np
import pytest

from hoigen.data.text import TextEncoder, embed_minilm
from hoigen.errors import HoigenError


def test_embeddings_are_cached_per_string(tmp_path):
    enc = TextEncoder(cache_dir=tmp_path)
    texts = ["lift the box, move the box, put down the box", "walk", "lift the box, move the box, put down the box"]
    e = enc.encode(texts)
    assert e.shape == (3, 384) and enc.computed == 2
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(e[0], e[2])
    np.testing.assert_allclose(e[1], embed_minilm(["walk"])[0], atol=1e-6)
    again = TextEncoder(cache_dir=tmp_path)  # a later run reads them from disk
    np.testing.assert_array_equal(again.encode(texts), e)
    assert again.computed == 0
    # related sentences are nearer than unrelated ones
    a, b, c = again.encode(["lift the chair", "pick up the chair", "walk"])
    assert a @ b > a @ c


def test_clip_needs_local_weights(tmp_path):
    with pytest.raises(HoigenError, match="needs the path of local CLIP"):
        TextEncoder("clip")
    with pytest.raises(HoigenError, match="unknown text encoder 'bert'"):
        TextEncoder("bert")
