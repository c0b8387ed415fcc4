"""Record the motion fingerprints that tests/test_reference_motion.py compares against (run it only
when a change of the motion is intended): the plan folders under plans/ with seeds 0 and 3, and
corpus sequences 0-5 of seed 7."""
import tempfile
import json
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from digest import motion_fingerprint as motion_digest
from hoigen.synthesis import synthesize
from hoigen.io.motion import load_motion
from hoigen.data.synth import make_sequence

REF = Path(__file__).resolve().parent
INSTR = {
    "office": ("office.json", "put the monitor on the desk and the chair in front of the desk"),
    "living_room": ("living_room.json", "I want to do yoga in front of the TV and put the storage bin next to the side table"),
    "dining_room": ("dining_room.json", "put the plate box on the sideboard and the trash can next to the sideboard"),
}
digests = {"plans": {}, "corpus": {}}
for name, (scene, instr) in INSTR.items():
    d = REF / "plans" / name
    for seed in (0, 3):
        out = Path(tempfile.mkdtemp()) / "motion.npz"
        synthesize(d, out=out, seed=seed, force=True)
        digests["plans"][f"{name}/seed{seed}"] = motion_digest(load_motion(out))
for idx in range(6):
    files, entries = make_sequence(idx, 7)
    for fname, m in files:
        digests["corpus"][f"seed7/{fname}"] = {**motion_digest(m), "kind": entries[0]["kind"]}
(REF / "fingerprints.json").write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
print(json.dumps({k: len(v) for k, v in digests.items()}))
