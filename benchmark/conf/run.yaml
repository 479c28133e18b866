# Root config of `bench run ablation=<name>`: train what is missing, predict, post-process,
# evaluate, log to MLflow, write tidy tables and render the ablation's figure.
#   bench run ablation=mvt [profile=smoke|cpu|paper] [dataset=synth-mouse] [seeds=[0,1]] [backbone=...]
defaults:
  - run_schema      # types and defaults (benchmark/core/schema.py): a misspelt key or a wrong type fails here
  - _self_          # then: the profile may set data_root etc.; the command line still wins
  - dataset: synth-fly
  - backbone: vit_small_patch16_224_dino
  - profile: cpu
  - ablation: mvt
  - override hydra/job_logging: none     # no log files or duplicated Lightning lines
  - override hydra/hydra_logging: none

data_root: datasets
results_dir: results
sample_data: ${repo_root:}/benchmark/sample_data   # real sample data shipped with the package
seeds: null          # null: the profile's run.seeds
n_train: null        # null: the ablation's n_train list, else the profile's run.n_train
jax_cache_dir: ~/.cache/mvpose-bench/jax   # compiled smoothers kept between runs, as `bench smooth` (null: off)
