"""ONNX export of the flow, DINO and decoder graphs, with a manifest (``mvo-export``).

Reading order: ``sources`` (checkpoint files -> eval-mode torch models, gather-only samplers; reading a
file in ``files``, the MVOFormer part in ``mvoformer_source``; the project's own file format is
``mvoformer.models.checkpoint_format``, shared with training) -> ``wrappers`` (the modules that become
graphs) -> ``registry`` (graphs, example inputs, the tolerance table) -> ``onnx_io`` (trace, clean, check
one graph) -> ``manifest`` -> ``exporter.export_model_dir``. ``parity`` compares ORT with torch;
``testing`` makes tiny random-weight model directories for tests. Reduced precision starts from an
exported fp32 directory: ``reduce.reduce_model_dir`` calibrates on real frames (``calibration``), tries
what ``precision_plan`` allows (``int8``, ``fp16``), compares and times each graph (``graph_speed``).

Nothing is imported here, so that ``mvoformer.export.<module>`` loads only what it needs.

>>> from mvoformer.export.sources import load_sources
>>> from mvoformer.export.exporter import export_model_dir
>>> models = load_sources("MVOFormer.pth", "Tartan-C-T-TSKH-kitti432x960-S.pth")
>>> export_model_dir(models, "models/mvoformer", height=480, width=640)
"""
