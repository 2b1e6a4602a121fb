#!/usr/bin/env bash
# The toy zoo (docs/results/toy_zoo_plan.md): every registered teacher on Table 1's eight toy rows
# and the three harder rows, seeds 1000-1009, 40 000 episodes per run (1100 runs), each row a
# resumable sweep directory kept as data the moment it is done (data/toy_zoo_parts/<row>.csv,
# committed row by row: the folders do not outlive a session); then data/toy_zoo.csv from them.
#   bash docs/results/configs/toy_zoo.sh [JOBS] [ROW ...]   # writes runs/toy-zoo/<row>/
set -euo pipefail
jobs=${1:-2}
here=$(dirname "$0")
shift || true
rows=(d2-linear-notl d2-linear-tl d2-sigmoid-notl d2-sigmoid-tl
      d3-linear-notl d3-linear-tl d3-sigmoid-notl d3-sigmoid-tl d2c20 d3c8 d2c20t4)
[ $# -gt 0 ] && rows=("$@")
results="${PYTHON:-python} $here/../../../scripts/results_docs.py"
for row in "${rows[@]}"; do
  spalp sweep "$here/toy_zoo/$row.toml" --out "runs/toy-zoo/$row" --jobs "$jobs"
  $results --collect-part toy_zoo "$row" "runs/toy-zoo/$row"
done
$results --merge toy_zoo
