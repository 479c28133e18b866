# ViT-B/16 image encoder of Segment Anything (SA-1B); single-view methods only.
# Any other timm model: backbone.name=<timm name>. Offline: backbone.weights=<file.safetensors or .pth>.
name: samvit_base_patch16.sa1b
pretrained: true      # timm hub weights (or the local weights file below); false = random init
weights: null         # local checkpoint path: safetensors or a torch state dict
kwargs: {}            # extra timm.create_model arguments (profiles shrink ViTs through these)
vit_only_kwargs: true # apply kwargs to timm VisionTransformer models only
resnet_kwargs: {}     # extra timm.create_model arguments for timm ResNet-family models only
allow_in_domain: false  # true: run on a backbone pretrained with labels of the dataset's own animal (the in_domain arm)
