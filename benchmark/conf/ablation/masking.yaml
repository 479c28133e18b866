# Patch masking versus view masking (Appendix "Patch and view masking"): pixel error and the
# training curves (heatmap loss per iteration).
name: masking
kind: networks
methods: [mvt, mvt_patchmask, mvt_viewmask]
n_train: null
