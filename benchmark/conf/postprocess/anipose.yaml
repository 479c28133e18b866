# Anipose's triangulation (aniposelib's triangulate_optim, its defaults): the whole sequence's 3D points fitted
# at once to robust (soft-l1) reprojection errors, temporal smoothness and limb lengths
# (methods/postprocess/anipose.py). Needs calibration. The pairwise median is postprocess=triangulate.
_target_: methods.postprocess.anipose_triangulation
_partial_: true
constraints: []            # keypoint-index pairs of constant length (Anipose's `constraints`; the eks ablation fills the dataset's skeleton)
constraints_weak: []
scale_smooth: 4.0
scale_length: 2.0
scale_length_weak: 0.5
reproj_error_threshold: 15.0
reproj_loss: soft_l1       # soft_l1 | huber | linear
n_deriv_smooth: 1
