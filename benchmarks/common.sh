# Shared by the benchmark shell scripts: `source benchmarks/common.sh`.
# show EVAL_JSON LABEL...: print the label and the success counts of a `b2m eval` JSON
# (with SHOW_LENGTH=1, also its mean episode length).
show() {
  .venv/bin/python -c "import json,os,sys; d=json.load(open(sys.argv[1])); r=d['rates']; print(*sys.argv[2:], *(f'{k} {v[\"successes\"]}' for k, v in r.items()), *(['mean length', d['mean_length']] if os.environ.get('SHOW_LENGTH') else []), flush=True)" "$@"
}
