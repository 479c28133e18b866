# Root config of `bench train`: train one network method on one dataset for one or more seeds,
# keep the best validation checkpoint, predict labeled frames (train/val/test) and videos as
# Lightning Pose CSVs per view. `bench train method=mvt_pp profile=cpu seeds=[0,1,2]`.
defaults:
  - _self_          # first: the profile may set data_root etc.; the command line still wins
  - dataset: synth-fly
  - method: mvt
  - backbone: vit_small_patch16_224_dino
  - profile: cpu

data_root: datasets          # where datasets live (synthetic ones are generated here when missing)
results_dir: results         # runs go to <results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/seed<seed>
shared_data: ${repo_root:}/../shared/data
seed: 0                      # seeds the split (train/val) and the model
seeds: null                  # a list trains an ensemble, one member per seed (overrides `seed`)
n_train: 200                 # labeled training frames (int or "all"); clipped to what the split has when `n_train_clip`
n_train_clip: true
run_dir: null                # explicit output folder (one seed only); null = the layout above
