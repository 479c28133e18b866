# Fig. 3f and the calibrated post-processor figure: post-processors of one ensemble, scored on every
# video frame against the renderer's ground truth (synthetic datasets). On an uncalibrated dataset
# the nonlinear EKS, triangulation and Anipose are left out with a notice.
name: eks
kind: eks
ensemble: {method: mvt_pp, uncalibrated_method: mvt, members: 3}
postprocessors:       # entries of the post-processor group (conf/postprocess) with their label and inflation
  - {label: ensemble median, postprocess: ensemble_median}
  - {label: linear EKS, postprocess: eks_linear, inflate: false}
  - {label: linear EKS + inflation, postprocess: eks_linear, inflate: true}
  - {label: nonlinear EKS, postprocess: eks_nonlinear, inflate: false}
  - {label: nonlinear EKS + inflation, postprocess: eks_nonlinear, inflate: true}
  - {label: triangulation (pairwise median), postprocess: triangulate}
  - {label: Anipose, postprocess: anipose}   # aniposelib's triangulate_optim (methods/postprocess/anipose.py)
