"""`hoigen data stats` reports the naturalness figures of metrics.naturalness per corpus: worst and
mean over the checked sequences, their bounds, and the sequences that break them."""

import math

from hoigen.data.stats import corpus_stats, naturalness_checks, sequence_naturalness
from hoigen.data.synth import INDEX_FILE
from hoigen.io.motion import load_motion
from hoigen.metrics.bounds import NATURALNESS_BOUNDS


def test_corpus_naturalness_block_aggregates_the_sequences(small_corpus):
    import json

    stats = corpus_stats(small_corpus, quality=True)
    block = stats["naturalness"]
    assert set(NATURALNESS_BOUNDS) <= set(block)
    index = json.loads((small_corpus / INDEX_FILE).read_text())
    main = [e for e in index["sequences"] if e["kind"] in ("interaction", "locomotion")]
    per = {e["id"]: naturalness_checks(sequence_naturalness(load_motion(small_corpus / e["file"]))) for e in main}
    for name, f in block.items():
        values = [c[name]["value"] for c in per.values() if c[name]["value"] is not None]
        assert f["measured"] == len(values)
        if values:
            assert math.isclose(f["worst"], max(values)) and math.isclose(f["mean"], sum(values) / len(values))
        assert f["bound"] == (" ".join(map(str, NATURALNESS_BOUNDS[name])) if name in NATURALNESS_BOUNDS else "")
        assert f["ok"] == all(c[name]["ok"] for c in per.values())
    failing = {bad["id"]: set(bad["bounds"]) for bad in stats["naturalness_failing"]}
    for sid, checks in per.items():
        assert failing.get(sid, set()) == {n for n, c in checks.items() if not c["ok"]}
    # The locomotion sequence carries nothing: its carry figures are not measured.
    walk = next(e["id"] for e in main if e["kind"] == "locomotion")
    assert per[walk]["fingertip_gap_holding_m"]["value"] is None and per[walk]["fingertip_gap_holding_m"]["ok"]
