# Fig. 3f and the calibrated post-processor figure: post-processors of one ensemble, scored on every
# video frame against the renderer's ground truth (synthetic datasets). On an uncalibrated dataset
# the nonlinear EKS and Anipose are left out with a notice.
name: eks
kind: eks
ensemble: {method: mvt_pp, uncalibrated_method: mvt, members: 3}
postprocessors:
  - {label: ensemble median, method: ensemble_median}
  - {label: linear EKS, method: eks_linear, inflate: false}
  - {label: linear EKS + inflation, method: eks_linear, inflate: true}
  - {label: nonlinear EKS, method: eks_nonlinear, inflate: false}
  - {label: nonlinear EKS + inflation, method: eks_nonlinear, inflate: true}
  - {label: Anipose (median), method: anipose}
