#!/usr/bin/env bash
# 300k-step SAC runs on Stump Tracks, one seed, each teacher, 2 envs, one torch thread each.
cd /work/main
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for t in random alp-gmm spalp; do
  nohup .venv/bin/spalp train stump-tracks --teacher $t --steps 300000 --eval-every 50000 \
    --n-envs 2 --seed 0 --out runs/walker/$t-s0 --no-progress > runs/walker/$t-s0.log 2>&1 &
done
