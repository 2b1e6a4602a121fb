#!/usr/bin/env bash
# 100k-step SAC runs on ball catching, one seed, each teacher, 1 env, one torch thread each (niced:
# they take the CPU left over by the walker runs).
cd /work/main
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl
for t in random alp-gmm spalp; do
  nohup nice -n 10 .venv/bin/spalp train ball-catching --teacher $t --steps 100000 --eval-every 20000 \
    --n-envs 1 --seed 0 --out runs/ball/$t-s0 --no-progress > runs/ball/$t-s0.log 2>&1 &
done
