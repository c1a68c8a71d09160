#!/bin/bash
# The recipe study (issue 35), one run (row, seed) at a time, pairs first: each unit is
#   ablation --table csfa --rows ROW --set seed=SEED --budgets 4 [the sitting's --set]
# into /work/runs-i35/out/<sitting>-<row>-s<seed>; a unit done is skipped. usage: units.sh SITTING-ROW-sSEED...
# (the base recipe's seeds 0 and 1 are docs/results/learning-curves/ablation-csfa-seeds-curves.json's
# budget-4 points: the same runs, bit for bit, which base-1-s0 checks)
cd /work/runs-i35/code
# PASSIVE: idle OpenMP threads sleep instead of spinning; on the shared cores spinning made a
# step 4-5x slower (25-33 s against 5-7 s, 1 stage at 72x96), and it changes no result
export OMP_NUM_THREADS=2 MKL_NUM_THREADS=2 OMP_WAIT_POLICY=PASSIVE
declare -A SETS=(
  [base]="" [all]="loss.stages=all" [wsd]="optim.schedule=wsd" [features]="model_args.msdpn.stage_input=features"
  [lr1e-4]="optim.lr=1e-4" [rgbdmap]="model_args.msdpn.stage_input=rgbd+map" [size114]="data.size=[114,152]"
)
declare -A ROWS=(
  [base]="1 2-conv" [all]="2-conv" [wsd]="1 2-conv" [features]="2-conv" [lr1e-4]="1 2-conv" [rgbdmap]="2-conv"
  [size114]="1 2-conv"
)
unit() {  # sitting row seed
  local name=$1-$2-s$3 out=/work/runs-i35/out/$1-$2-s$3
  [ -f $out/done ] && return 0
  local args=(--rows $2 --set seed=$3 --budgets 4)
  [ -n "${SETS[$1]}" ] && args+=(--set "${SETS[$1]}")
  local t0=$(date +%s)
  echo "$(date -u +%FT%TZ) start $name: ${args[*]}" >> /work/runs-i35/logs/study.log
  nice -n 19 .venv/bin/msdpn-bench ablation --dataset synthetic --preset quick --table csfa \
    --cache /work/runs-i35/cache --no-progress --out $out "${args[@]}" --json > /work/runs-i35/logs/$name.json \
    2> /work/runs-i35/logs/$name.err
  local rc=$?
  echo "$(date -u +%FT%TZ) end $name rc=$rc wall_s=$(( $(date +%s) - t0 )) load=$(cut -d' ' -f1-3 /proc/loadavg)" >> /work/runs-i35/logs/study.log
  [ $rc = 0 ] && echo "${args[*]} wall_s=$(( $(date +%s) - t0 ))" > $out/done
}
for u in "$@"; do
  [[ $u =~ ^(.+)-(1|2-conv)-s([0-9]+)$ ]] && unit "${BASH_REMATCH[1]}" "${BASH_REMATCH[2]}" "${BASH_REMATCH[3]}"
done
