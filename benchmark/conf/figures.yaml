# `bench figures [ablation=<name>] [results_dir=results]`: re-render figures from logged tables only.
results_dir: results
ablation: null
