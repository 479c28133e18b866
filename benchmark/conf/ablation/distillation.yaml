# Fig. 4b and the frame-selection figure: EKS distillation. The ensemble (shared with ablation=eks)
# predicts the videos, mvEKS smooths them, pseudo-labels are picked per video by sigma2_max (keep N_f)
# and k-means on 3D poses (N_v clusters), and one model of the ensemble's method is retrained on the
# labeled split plus those frames. Scored on a held-out video (renderer ground truth) and the labeled
# test frames. On an uncalibrated dataset triangulation and ResNet-50 + Anipose are left out.
name: distillation
kind: distillation
ensemble: {method: mvt_pp, uncalibrated_method: mvt, members: 3}
postprocessor: null        # a conf/postprocess entry; null: eks_nonlinear when calibrated, eks_linear otherwise
inflate: true              # variance inflation in the post-processor (its posterior variance ranks frames)
keep_fraction: null        # N_f = this share of each video's frames; null: the dataset's distill_keep_fraction
                           # (the Appendix's ratios: fly 450/600 = 0.75, mouse 21k/30k = 0.70, chickadee 1.2k/1.8k = 0.67), else 0.75
n_keep: null               # or a fixed N_f per video
n_per_video: 100           # N_v: k-means clusters = pseudo-labeled frames per video
curve: [25, 50, 200]       # more N_v values for the error-vs-pseudo-labels curve (first seed only)
kmeans_seed: 0
distilled_seeds: null     # seeds of the distilled model (null: `seeds=`, else the profile's run.seeds); the members' seeds are `seeds=` or 0..members-1
pseudo_videos: null        # video sessions to pseudo-label; null: all but the held-out one(s)
eval_videos: null          # video sessions scored against ground truth; null: the last session
baselines: {random: true, median: true, resnet50: true}
# Fig. 4b's claims, as paired differences by seed (method - baseline) on the held-out video and the test
# frames (claims.csv and the summary); EKS is one output of the whole ensemble, paired with every seed
claims:
  - [distilled, ensemble member]
  - [EKS, ensemble member]
  - [distilled, EKS]
  - [distilled + triangulation, distilled]
  - [random selection, distilled]
  - [median pseudo-labels, distilled]
