#!/usr/bin/env bash
# Table 1's eight toy configurations for the baselines RIAC and Covar-GMM (#15): 3 seeds,
# 40 000 episodes, as docs/results/table1.md ran random, ALP-GMM and SPALP.
#   bash docs/results/configs/toy_baselines.sh [JOBS]    # writes runs/toy-baselines/<row>/
set -euo pipefail
jobs=${1:-2}
for d in 2 3; do
  for g in linear sigmoid; do
    for tl in no-transfer transfer; do
      row="d$d-$g-$([ "$tl" = transfer ] && echo tl || echo notl)"
      spalp toy --teacher riac covar-gmm --dims "$d" --growth "$g" --"$tl" --episodes 40000 \
        --seeds 0 1 2 --jobs "$jobs" --quiet --out "runs/toy-baselines/$row"
    done
  done
done
