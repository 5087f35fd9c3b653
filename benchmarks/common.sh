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
