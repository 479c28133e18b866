# MVT + view masking: one random view masked from iteration 800, two from 2900 (when V > 2).
_target_: methods.networks.mvt.make_method
name: mvt_viewmask
photometric_augment: true
view_mask: {one_from: 800, two_from: 2900}
