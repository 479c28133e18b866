# ResNet-50 baseline: single-view, deconvolution heatmap head, the single-view augmentations.
# The method fixes its backbone (timm resnet50); the backbone group's pretrained/weights still apply.
_target_: methods.networks.svt.make_method
name: resnet50
geometric_augment: true
photometric_augment: true
backbone: {name: resnet50}
