"""One network run, from its key to its scores: the home of everything a trained network of the harness is.

- `spec`: what a run is (`RunSpec`), its key (`network_run_key`: config, dataset digest and code) and
  train-or-reuse (`execute_run`, `train_registered`), the one way `bench train` and the ablations run one.
- `train`: the run's body (`train_one`): split, train, predict labeled frames and videos; its folder layout.
- `scoring`: the run scored against the mean-pose floor and logged (`train_and_score`).
- `shared`: what runs share: the run folder (`run_dir_for`, `run_folder_key`), the dataset (made when a
  synthetic one is missing), the seeded split, image size and backbone.
- `pretrain`: the backbone a run starts from (`bench pretrain`'s cached or shipped weights, the in-domain guard).
- `topdown`, `boxes`: cropped datasets' detector, boxes and top-down video predictions, and the box study.
"""
