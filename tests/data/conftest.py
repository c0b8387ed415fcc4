"""A small procedural corpus shared by the data tests (made once per session)."""

import pytest

from hoigen.data.synth import synth_corpus

N_SEQUENCES = 3  # two interactions and the walk (sequence 2 of seed 0)


@pytest.fixture(scope="session")
def small_corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("learn_corpus")
    synth_corpus(d, N_SEQUENCES, seed=0, workers=1)
    return d


@pytest.fixture(scope="session")
def corpus_sequences(small_corpus):
    from hoigen.data.sequence import load_corpus

    return load_corpus(small_corpus)
