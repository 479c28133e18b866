# Backbone comparison (single-view models): ResNet-50 and the pretrained transformers, plus any
# `backbone=<timm name>` given on the command line (and `backbone.weights=<file>` for local weights).
# At profile=cpu the transformers are shrunk to the profile's tiny width/depth (random init), so the
# comparison there is of architecture families, not of the pretrained checkpoints (SAM is shrunk
# too: `vit_only_kwargs=false` lets the profile's size arguments reach its encoder).
name: backbones
kind: networks
user_backbone_is_entry: true
user_backbone_method: svt
methods:
  - {name: resnet50, label: ResNet-50}
  - {name: svt, label: ViT-S/16 DINO, overrides: [backbone=vit_small_patch16_224_dino]}
  - {name: svt, label: ViT-B/16 DINO, overrides: [backbone=vit_base_patch16_224_dino]}
  - {name: svt, label: ViT-B/16 MAE, overrides: [backbone=vit_base_patch16_224_mae]}
  - {name: svt, label: SAM ViT-B, overrides: [backbone=samvit_base_patch16_sa1b, backbone.vit_only_kwargs=false]}
n_train: null
