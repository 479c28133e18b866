# Appendix "Automatic smoothing for mvEKS": NLL versus the smoothing parameter s per keypoint, and the
# s chosen per keypoint by Adam (lr 0.25) on log s. Sources: the trained ensemble's first video, and
# the real 5-member mirror-mouse ensemble shipped in sample_data (skipped with a notice where absent).
name: smoothing
kind: smoothing
ensemble: {method: mvt_pp, uncalibrated_method: mvt, members: 3}
sources:
  - {kind: trained}
  - {kind: files, name: mirror-mouse ensemble, dir: "${sample_data}/ensembles/mirror-mouse-separate", views: [top, bot], fps: 250}
