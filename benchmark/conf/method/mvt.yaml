# Multi-view transformer: all views' patch tokens in one sequence (fixed position encoding per patch +
# a learnable view embedding per view), same head as svt; photometric augmentation only.
_target_: methods.networks.mvt.make_method
name: mvt
photometric_augment: true
