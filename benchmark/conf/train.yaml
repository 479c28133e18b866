# Root config of `bench train`: train one network method on one dataset for one or more seeds,
# keep the best validation checkpoint, predict labeled frames (train/val/test) and videos as
# Lightning Pose CSVs per view. `bench train method=mvt_pp profile=cpu seeds=[0,1,2]`.
defaults:
  - train_schema    # types and defaults (benchmark/core/schema.py): a misspelt key or a wrong type fails here
  - _self_          # then: the profile may set data_root etc.; the command line still wins
  - dataset: synth-fly
  - method: mvt
  - backbone: vit_small_patch16_224_dino
  - profile: cpu

data_root: datasets          # where datasets live (synthetic ones are generated here when missing)
results_dir: results         # runs go to <results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/seed<seed>[-pseudo-<digest>]
sample_data: ${repo_root:}/benchmark/sample_data   # real sample data shipped with the package
seed: 0                      # seeds the split (train/val) and the model
seeds: null                  # a list trains an ensemble, one member per seed (overrides `seed`)
n_train: ${run.n_train}       # labeled training frames (int or "all"; default: the profile's run.n_train); more than the split holds is an error
run_dir: null                # explicit output folder (one seed only); null = the layout above
# detector: (cropped datasets; paper Appendix A.3) and pseudo_labels: (distillation) take their defaults and
# types from benchmark/core/schema.py (DetectorSection, PseudoLabelsSection): e.g. `detector.iterations=500`.
# Videos of a cropped dataset are predicted top-down: a coarse detector (trained once per dataset and config,
# cached under <results_dir>/networks/<dataset>/detector/<hash>/) finds the animal in each full frame, the pose
# network predicts the crop, predictions go back to full-frame pixels. Its training frames: synthetic presets
# render them into <dataset root>/detector-frames; real data names them with the dataset config's
# `detector_data: <folder>`.
