"""Refactors of the generator leave its motion unchanged: fixed plans (tests/reference/plans) and
corpus sequences, synthesized with fixed seeds, match the fingerprints recorded before the
generator interface existed (tests/reference/fingerprints.json).

When motion is changed on purpose, regenerate the fingerprints with
`python tests/reference/make_fingerprints.py` and say so in the commit.
"""

import json
import sys
from pathlib import Path

import pytest

REF = Path(__file__).resolve().parent / "reference"
sys.path.insert(0, str(REF))
from digest import compare, motion_fingerprint  # noqa: E402

EXPECTED = json.loads((REF / "fingerprints.json").read_text())


@pytest.mark.parametrize("case", ["office/seed0", "living_room/seed0", "dining_room/seed3"])
def test_plan_synthesis_matches_reference(case, tmp_path):
    from hoigen.io.motion import load_motion
    from hoigen.synthesis import synthesize

    name, seed = case.split("/seed")
    out = synthesize(REF / "plans" / name, out=tmp_path / "motion.npz", seed=int(seed))
    assert compare(EXPECTED["plans"][case], motion_fingerprint(load_motion(out))) == []


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_corpus_sequence_matches_reference(index):
    from hoigen.data.synth import make_sequence

    files, _ = make_sequence(index, 7)
    for fname, motion in files:
        assert compare(EXPECTED["corpus"][f"seed7/{fname}"], motion_fingerprint(motion)) == [], fname
