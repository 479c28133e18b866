# Root config of every `bench` verb. Override any key on the command line: `bench data make dataset=synth-mouse`.
defaults:
  - dataset: synth-fly
  - _self_

data_root: datasets          # where datasets live (synthetic ones are generated here)
data_variant: ""             # sub-folder for synthetic datasets: the smoke profile's go to <data_root>/smoke/
results_dir: results         # MLflow store, tables, figures
sample_data: ${repo_root:}/benchmark/sample_data   # the real sample data shipped with the package (read-only)
seed: 0
