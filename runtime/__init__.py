"""The deployment runtime: numpy, onnxruntime and OpenCV only (never torch)."""
