#!/usr/bin/env bash
# Exploration data that carries the object (`b2m collect explore --carry-prob P`, b2m's) against the default D',
# in which the object is never lifted and the encoder misreads the carry over the bin (benchmarks/gate_alarms.py).
#   bash benchmarks/explore_carry.sh [results] [P] [SEEDS...]
# On a `b2m reproduce` folder: collects D' with --carry-prob P (default 0.6) into <results>/data/explore-carry[P].hdf5 (P in the name unless 0.6),
# trains an encoder on it as the paper preset trains its own (3000 steps, seed 0) into <results>/runs/encoder-carry[P],
# the pick-and-drop density on that encoder (<results>/runs/density-pick-and-drop-carry[P]), the latent error by
# region (benchmarks/encoder_regions.py, beside the default encoder), then BC+R (the paper's blend and gate) in the
# four pick-and-drop BC+R cells on the given evaluation seeds (default 3 4, disjoint from the tables'; 100 episodes
# each; JSONs in <results>/explore-carry[P]/). Compare with the default encoder's cells on the same seeds, e.g. the
# q = 0.02 rows of `benchmarks/eps_quantile.py --seeds 3 4`. Also trains the push density on the new encoder
# (<results>/runs/density-push-carry[P]) and evaluates push nominal on the same seeds. Stages whose output exists are reused.
# BLEND=tangent and/or PERSIST=K pass `--blend` / `--gate-persist` to BC+R (names end in -tangent / -pK):
#   BLEND=tangent bash benchmarks/explore_carry.sh results 0.6 0 1 2 3 4
# ENC_SEED=S trains the encoder (and both densities) with training seed S instead of 0, on the same data
# (runs and JSONs end in -sS): ENC_SEED=1 bash benchmarks/explore_carry.sh results 0.6 3 4
# P=0 is the control: the reproduction's own D' (<results>/data/explore.hdf5, never lifted), with names -default;
# with ENC_SEED=0 that is the reproduction's encoder itself, so use it with another seed:
#   ENC_SEED=1 bash benchmarks/explore_carry.sh results 0 3 4
# PUSH=0 skips the push density and the push cells.
# SELECT=equivariance keeps the encoder checkpoint with the least valid equivariance residual (`b2m train encoder
# --select-on`, b2m's default since 2026-12-22; names end in -eq): SELECT=equivariance ENC_SEED=2 bash ... results 0 3 4.
# WARMUP=W ramps the encoder's lr up over its first W steps (`b2m train encoder --warmup-steps`, names end in -wW):
# SELECT=equivariance WARMUP=200 ENC_SEED=1 bash ... results 0 3 4.
# This script's default stays SELECT=loss, the rule its earlier runs were trained with, so that their commands still
# name and reproduce them.
set -euo pipefail
R=${1:-results}; P=${2:-0.6}; shift 2 || shift $#
SEEDS=${*:-3 4}
BLEND=${BLEND:-linear}; PERSIST=${PERSIST:-1}
TAG=$( [ $BLEND = linear ] || echo -$BLEND )$( [ $PERSIST = 1 ] || echo -p$PERSIST )
export MUJOCO_GL=egl
ENC_SEED=${ENC_SEED:-0}
PUSH=${PUSH:-1}
SELECT=${SELECT:-loss}
WARMUP=${WARMUP:-0}
B=.venv/bin/b2m; RUNS=$R/runs
if [ $P = 0 ]; then
  [ $ENC_SEED != 0 ] || [ $SELECT != loss ] || [ $WARMUP != 0 ] || { echo "P=0 with ENC_SEED=0 is <results>/runs/encoder itself: give ENC_SEED another seed" >&2; exit 2; }
  D=default; XD=explore
else
  D=carry$( [ $P = 0.6 ] || echo $P ); XD=explore-$D
fi
DATA=$R/data/$XD.hdf5
N=$D$( [ $ENC_SEED = 0 ] || echo -s$ENC_SEED )$( [ $SELECT = loss ] || echo -eq )$( [ $WARMUP = 0 ] || echo -w$WARMUP ); ENC=$RUNS/encoder-$N; OUT=$R/explore-$N
mkdir -p $OUT
source benchmarks/common.sh
[ -f $DATA ] || $B collect explore --carry-prob $P --out $DATA
[ -f $ENC/model.safetensors ] || $B train encoder --data $DATA --out $ENC --steps 3000 --seed $ENC_SEED --select-on $SELECT --warmup-steps $WARMUP --overwrite \
    --diagnose-data $R/data/pick-and-drop.hdf5 $R/data/push.hdf5 2>&1 | tr '\r' '\n' | grep -a "^encoder"
train_density $R/data/pick-and-drop.hdf5 $ENC $RUNS/density-pick-and-drop-$N --seed $ENC_SEED
[ $PUSH = 0 ] || train_density $R/data/push.hdf5 $ENC $RUNS/density-push-$N --seed $ENC_SEED
.venv/bin/python benchmarks/encoder_regions.py --results $R --encoders encoder encoder-$N --explore explore $XD --tag $N
cell() {  # seed, task, BC run, condition: one BC+R eval on the new encoder (skipped if its JSON exists)
  local s=$1 task=$2 pol=$3 c=$4 f=$OUT/s$1-$3-$4$TAG.json
  [ -f $f ] || $B eval --task $task --condition $c --policy $RUNS/$pol --encoder $ENC \
      --density $RUNS/density-$task-$N --blend $BLEND --gate-persist $PERSIST --seed $s --out $f > /dev/null
  show $f "seed $s $pol $c BC+R $BLEND${TAG#-$BLEND}, encoder $N:"
}
for s in $SEEDS; do
  for c in nominal perturbed; do
    for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do cell $s pick-and-drop $pol $c; done
  done
  [ $PUSH = 0 ] || cell $s push bc-push nominal
done
