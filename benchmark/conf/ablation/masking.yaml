# Patch masking versus view masking (Appendix "Patch and view masking"): pixel error and the
# training curves (heatmap loss per iteration).
name: masking
kind: networks
methods: [mvt, mvt_patchmask, mvt_viewmask]
n_train: null
# paired test-error differences by seed (claims.csv): each masking against MVT, and the paper's ordering
# (patch masking better than view masking)
claims:
  - [mvt_patchmask, mvt]
  - [mvt_viewmask, mvt]
  - [mvt_patchmask, mvt_viewmask]
