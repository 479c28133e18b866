# Root config of every `bench` verb. Override any key on the command line: `bench data make dataset=synth-mouse`.
defaults:
  - dataset: synth-fly
  - _self_

data_root: datasets          # where datasets live (synthetic ones are generated here)
results_dir: results         # MLflow store, tables, figures
shared_data: ${repo_root:}/../shared/data   # the read-only real data beside the repository
seed: 0
