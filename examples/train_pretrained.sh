#!/usr/bin/env bash
# Reproduce the bundled encoders in pretrained/ (CPU; the budgets are those recorded in each
# model's sidecar). Every step resumes where it stopped when re-run.
set -euo pipefail
DATA=${DATA:-data/pretrained}  # its own folders: data/simple is the benchmark's (other walks)
RUNS=${RUNS:-runs}
MAIN_IMAGES=${MAIN_IMAGES:-100000}    # image-vae-simple-k16 (the main job's encoder): images seen
IMAGE_IMAGES=${IMAGE_IMAGES:-16000}   # the other image VAEs: images seen in training
RANGE_EPOCHS=${RANGE_EPOCHS:-3}
RANGE_CLUTTERED_EPOCHS=${RANGE_CLUTTERED_EPOCHS:-1}  # the bundled one had 1 epoch (time budget)
lidar-nav collect --preset simple --rooms 250 --trajectories 10 --max-steps 20 --out "$DATA/simple" --workers 2
lidar-nav collect --preset cluttered --rooms 100 --trajectories 25 --max-steps 20 --out "$DATA/cluttered" --workers 2

train() {  # name, then train-vae arguments
  local name=$1; shift
  local resume=()
  [ -f "$RUNS/$name/config.json" ] && resume=(--resume)
  lidar-nav train-vae --run-dir "$RUNS/$name" "${resume[@]}" "$@"
  lidar-nav export-vae --run-dir "$RUNS/$name" --name "$name" --out pretrained
}
train image-vae-simple-k16 --model image --dataset "$DATA/simple" --latent-dim 16 --epochs 100 --max-images "$MAIN_IMAGES"
train range-vae-simple-k16 --model range --dataset "$DATA/simple" --latent-dim 16 --epochs "$RANGE_EPOCHS"
train image-vae-simple-k16-beta3 --model image --dataset "$DATA/simple" --latent-dim 16 --beta 3 --epochs 100 --max-images "$IMAGE_IMAGES"
train image-vae-cluttered-k32 --model image --dataset "$DATA/cluttered" --latent-dim 32 --epochs 100 --max-images "$IMAGE_IMAGES"
train range-vae-cluttered-k32 --model range --dataset "$DATA/cluttered" --latent-dim 32 --epochs "$RANGE_CLUTTERED_EPOCHS"
# The pole-carrying variants: small objects' beams weighted x20 in the likelihood. Their
# sidecars' "dataset" entries record the collections they were trained on.
train range-vae-simple-k16-small-objects-x20 --model range --dataset "$DATA/simple" --latent-dim 16 --small-object-weight 20 --batch-size 64 --max-images 128000
train range-vae-cluttered-k32-small-objects-x20 --model range --dataset "$DATA/cluttered" --latent-dim 32 --small-object-weight 20 --batch-size 64 --max-images 192000

# Real scans: MIT Killian Court (rtb-data), split by blocks of 100 consecutive scans.
REAL_EPOCHS=${REAL_EPOCHS:-5}
lidar-nav import-scans --source killian --out "$DATA/real" --block-scans 100
train image-vae-real-k16 --model image --dataset "$DATA/real" --latent-dim 16 --epochs "$REAL_EPOCHS"
train range-vae-real-k16 --model range --dataset "$DATA/real" --latent-dim 16 --epochs $((REAL_EPOCHS * 3))
