"""The MVOFormer network: flow-intrinsics encoder, iterative pose decoder, motion-semantic block."""
