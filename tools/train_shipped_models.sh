#!/usr/bin/env bash
# Remake the four shipped motion models (src/hoigen/models/) from scratch on 2 CPU cores:
#   tools/train_shipped_models.sh OUT      (about 85 minutes with nothing else running)
# OUT/corpus, OUT/features and OUT/ckpt/{coarse,refine,nav,finger}; run again to resume
# after an interruption (each step that finished is skipped, a training resumes).
set -euo pipefail
out=${1:?usage: tools/train_shipped_models.sh OUT}
hoigen=${HOIGEN:-hoigen}
mkdir -p "$out"
[ -f "$out/corpus/index.json" ] || $hoigen data synth --out "$out/corpus" --sequences 200 --workers 2
[ -f "$out/features/manifest.json" ] || $hoigen data features "$out/corpus" --out "$out/features" --workers 2
common=(--batch-size 16 --lr 0.0005 --warmup 200 --val-every 500 --checkpoint-every 500 --d-model 128
        --layers 4 --heads 4 --velocity-weight 1.0 --save-dtype float32 --seed 0 --threads 2)
for spec in coarse:10000:0 refine:8000:0 nav:10000:0 finger:6000:0; do  # model:steps:foot weight
  IFS=: read -r model steps feet <<< "$spec"
  resume=()
  [ -d "$out/ckpt/$model/state" ] && resume=(--resume)
  $hoigen train "$model" --data "$out/features" --out "$out/ckpt/$model" --steps "$steps" --foot-weight "$feet" \
    "${common[@]}" "${resume[@]}"
done
