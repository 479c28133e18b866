# `bench figures [ablation=<name>] [results_dir=results]`: re-render figures from logged tables only.
# `ablation=<name>` picks one entry of the ablation group (conf/ablation/); none: every ablation with tables.
defaults:
  - optional ablation: null
  - _self_

results_dir: results
