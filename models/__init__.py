"""MVOFormer and its parts in PyTorch: Sea-RAFT, DINOv3, the flow-intrinsics encoder and pose decoder.

Import the subpackages directly; this package imports nothing so that ``mvoformer.models.synthetic``
stays usable without torch.
"""
