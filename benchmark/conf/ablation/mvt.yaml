# Fig. 2c and the MVT ablation figure: single-view ViT vs multi-view transformer and its additions.
# On an uncalibrated dataset the 3D variants (mvt_3d, mvt_pp) are left out with a notice.
name: mvt
kind: networks
methods: [svt, mvt, mvt_patchmask, mvt_3d, mvt_pp]
n_train: null        # null: the profile's run.n_train
# the paper's claims, as paired test-error differences by seed (method - baseline; claims.csv and the summary)
claims: [[mvt, svt], [mvt_patchmask, mvt], [mvt_3d, mvt], [mvt_pp, mvt], [mvt_pp, svt]]
