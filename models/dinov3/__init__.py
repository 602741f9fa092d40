"""DINOv3 ViT-S/16 and ViT-S+/16 backbones (facebookresearch/dinov3), frozen feature extractors."""
