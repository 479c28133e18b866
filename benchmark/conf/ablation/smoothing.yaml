# Appendix "Automatic smoothing for mvEKS": NLL versus the smoothing parameter s per keypoint, and the
# s chosen per keypoint by Adam (lr 0.25) on log s. Sources: the trained ensemble's first video, and
# the real 5-member mirror-mouse ensemble shipped in sample_data (skipped with a notice where absent).
# The synthetic source is the s study against ground truth (issue 15): error and NLL against a fixed s,
# and the s of every rule of methods/postprocess/s_rules.py, linear and nonlinear with inflation, on the
# network-like cases of benchmark/synthetic/ensembles.py (tune: the case the default rule was chosen on;
# the others differ in seed, rig and error mix). profile=smoke: the first case, 150 frames, linear only.
name: smoothing
kind: smoothing
ensemble: {method: mvt_pp, uncalibrated_method: mvt, members: 3}
sources:
  - {kind: trained}
  - {kind: files, name: mirror-mouse ensemble, dir: "${sample_data}/ensembles/mirror-mouse-separate", views: [top, bot], fps: 250,
     panel_keypoint: paw1LH}   # traces + Mahalanobis panels of this keypoint (the paper's), figures/inflation.py
  - {kind: synthetic, cases: [tune, heldout-seed, heldout-rig, heldout-mix], n_frames: 600,
     smoothers: [eks_linear, eks_nonlinear], rules: [paper, constant_r, heldout, lomo, cv_min]}
