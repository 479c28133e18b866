# Anipose's triangulation (aniposelib's triangulate_optim with the Anipose tool's default settings, its config's
# `triangulation` section): the whole sequence's 3D points fitted at once to robust (soft-l1) reprojection errors,
# temporal smoothness and limb lengths (methods/postprocess/anipose.py). Needs calibration. The pairwise median
# is postprocess=triangulate.
_target_: methods.postprocess.anipose_triangulation
_partial_: true
constraints: []            # keypoint-index pairs of constant length (Anipose's `constraints`)
constraints_weak: []
scale_smooth: 2.0
scale_length: 2.0
scale_length_weak: 1.0
reproj_error_threshold: 5.0
reproj_loss: soft_l1       # soft_l1 | huber | linear
n_deriv_smooth: 3
# Anipose drops 2D points scored below 0.8 (DeepLabCut's scores); this suite's networks score their heatmap peak,
# 0.33-0.63 (5th-95th percentile, MVT++ on synth-fly video): 0.8 leaves nothing to fit, so no cut by default
score_threshold: 0.0       # ensemble likelihood below it: left out of the fit
