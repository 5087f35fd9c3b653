# Shared by the benchmark shell scripts: `source benchmarks/common.sh`.
# show EVAL_JSON LABEL...: print the label and the success counts of a `b2m eval` JSON
# (with SHOW_LENGTH=1, also its mean episode length).
show() {
  .venv/bin/python -c "import json,os,sys; d=json.load(open(sys.argv[1])); r=d['rates']; print(*sys.argv[2:], *(f'{k} {v[\"successes\"]}' for k, v in r.items()), *(['mean length', d['mean_length']] if os.environ.get('SHOW_LENGTH') else []), flush=True)" "$@"
}
# train_density DATA ENCODER_RUN OUT [FLAGS...]: `b2m train density` unless OUT already holds a model;
# prints its summary line. Its FC width is DENSITY_HIDDEN (default 16, the paper's and `b2m train density`'s, which
# every script's recorded figures were measured with; benchmarks/density_hidden.sh sets it).
train_density() {
  local data=$1 enc=$2 out=$3; shift 3
  [ -f $out/model.safetensors ] || .venv/bin/b2m train density --data $data --encoder $enc --out $out --overwrite \
      --hidden ${DENSITY_HIDDEN:-16} "$@" \
      2>&1 | tr '\r' '\n' | grep -a "^density:"
}
# bc_rows RESULTS TAG BC: per evaluation seed in EVAL_SEEDS (default "0 1 2"), the `failure_modes.py` rows named in
# ROWS for the BC run BC under RESULTS/runs, 100 episodes each, outputs tagged TAG. Rows: after the authors' push,
# bc (BC alone), paper (the paper's method) and debounced (`BC+R debounced`: tangent blend, persist 3, release 3),
# via-density (debounced on density-pick-and-drop-via); after the other quadrant's push, q2-bc and q2-debounced; at
# nominal, nominal-bc and nominal-debounced.
bc_rows() {
  local r=$1 tag=$2 bc=$3 s row
  local deb=(--blend tangent --gate-persist 3 --gate-release 3)
  fm() { .venv/bin/python benchmarks/failure_modes.py --results $r --tag $tag --policy $bc "$@" 2>&1 | tr '\r' '\n' \
      | grep -a "^benchmarks/results\|^outcomes\|Error"; }
  for s in ${EVAL_SEEDS:-0 1 2}; do
    for row in $ROWS; do
      case $row in
        bc) fm --bc-only --condition perturbed --seed $s;;
        paper) fm --condition perturbed --seed $s;;
        debounced) fm "${deb[@]}" --condition perturbed --seed $s;;
        via-density) fm "${deb[@]}" --density density-pick-and-drop-via --condition perturbed --seed $s;;
        q2-bc) fm --bc-only --condition perturbed --quadrant 2 --seed $s;;
        q2-debounced) fm "${deb[@]}" --condition perturbed --quadrant 2 --seed $s;;
        nominal-bc) fm --bc-only --condition nominal --seed $s;;
        nominal-debounced) fm "${deb[@]}" --condition nominal --seed $s;;
        *) echo "bc_rows: unknown row $row" >&2; return 2;;
      esac
    done
  done
}
