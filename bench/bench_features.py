"""Time and size of `hoigen data features` on a corpus, cold (every BPS computed) and warm (the
BPS cache from the first run), e.g.

    hoigen data synth --out /tmp/corpus --sequences 200 --workers 2
    python bench/bench_features.py /tmp/corpus --workers 2
"""

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from hoigen.data.cache import build_feature_cache


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("corpus", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp()) / "features"
    try:
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            m = build_feature_cache(args.corpus, out, workers=args.workers)
            windows = {k: sum(v.values()) for k, v in m["windows"].items()}
            print(f"{label}: {time.perf_counter() - t0:.1f} s wall, {m['bytes'] / 2**20:.1f} MB, "
                  f"BPS {m['bps']['entries']} entries ({m['bps']['computed']} computed), windows {windows}")
    finally:
        shutil.rmtree(out.parent)


if __name__ == "__main__":
    main()
