# MVT + patch masking: no masking before iteration 700, then 10% -> 50% of the patches of every view,
# linearly by iteration 5000 (iterations of the paper's 5000-iteration recipe; scaled to the profile).
_target_: methods.networks.mvt.make_method
name: mvt_patchmask
photometric_augment: true
patch_mask: {start: 700, end: 5000, ratio: [0.1, 0.5], patch: null}   # patch null = the backbone's patch size
