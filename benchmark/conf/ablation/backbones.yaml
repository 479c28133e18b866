# Backbone comparison (single-view models): ResNet-50 and the pretrained transformers, plus any
# `backbone=<timm name>` given on the command line (and `backbone.weights=<file>` for local weights).
# At profile=cpu no hub checkpoint can be had offline, so the entries there (methods_by_profile.cpu)
# compare the profile's small ViT pretrained here by `bench pretrain` in each arm (leave the target animal's
# corpus out, MAE on images only, the generic procedural creatures, the target's own labels: in_domain) and
# from random init, beside a random-init ResNet-50 (the profile's output stride 16). At profile=smoke the hub transformers are shrunk to random init (SAM too:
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
  # profile=cpu: the pretraining arms of issue 33 (benchmark/network_run/pretrain.py), each fine-tuned as the MVT; only
  # leave_target_out, mae and generic are candidates for the default (docs/results/backbone_choice/RULE.md)
  cpu:
    - {name: resnet50, label: ResNet-50 (random init; output stride 16)}
    - {name: mvt, label: random init, overrides: [backbone.pretrained=false]}
    - {name: mvt, label: leave_target_out, overrides: [pretrain.leave_out_target=true]}
    - {name: mvt, label: mae, overrides: [pretrain.objective=mae, pretrain.leave_out_target=false]}
    - {name: mvt, label: generic, overrides: ["pretrain.datasets=[synth-creatures]", "pretrain.seeds=[1000,1001]", pretrain.leave_out_target=false]}
    - {name: mvt, label: in_domain, overrides: [pretrain.leave_out_target=false, backbone.allow_in_domain=true]}
n_train: null
