# Single-view transformer (ViTPose-style): each view through the backbone on its own, shared light
# upsampling heatmap head; per-view geometric (rotation, elastic, crop-and-pad) + photometric augmentation.
_target_: methods.networks.svt.make_method
name: svt
geometric_augment: true
photometric_augment: true
