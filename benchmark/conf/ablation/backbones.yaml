# Backbone comparison (single-view models): ResNet-50 and the pretrained transformers, plus any
# `backbone=<timm name>` given on the command line (and `backbone.weights=<file>` for local weights).
# At profile=cpu no hub checkpoint can be had offline, so the entries there (methods_by_profile.cpu)
# compare the profile's small ViT from random init with the same ViT pretrained here by `bench pretrain`
# (supervised heatmaps on a rendered corpus, or MAE on the same images), beside a random-init ResNet-50
# (the profile's output stride 16). At profile=smoke the hub transformers are shrunk to random init (SAM too:
# `vit_only_kwargs=false` lets the profile's size arguments reach its encoder).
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
methods_by_profile:
  cpu:
    - {name: resnet50, label: ResNet-50 (random init; output stride 16)}
    - {name: svt, label: ViT (random init), overrides: [backbone.pretrained=false]}
    - {name: svt, label: ViT (pretrained here; supervised), overrides: [pretrain.objective=supervised]}
    - {name: svt, label: ViT (pretrained here; MAE), overrides: [pretrain.objective=mae]}
n_train: null
