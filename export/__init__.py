"""ONNX export of the flow, DINO and decoder graphs, with a manifest."""
