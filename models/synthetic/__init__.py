"""Synthetic scenes with exact flow and poses (numpy + OpenCV only, no torch).

Reading order, one job per module:
    textures.py  tileable procedural textures, mip-mapped atlas sampled with cv2.remap
    camera.py    the pinhole camera (runtime intrinsics + size), conventions (camera x right / y down / z
                 forward, world y down), trajectories
    scene.py     random scenes around a trajectory: ground, walls, boxes near and far, sky, moving boxes
    render.py    vectorised ray casting (ray-plane, ray-box slabs), per-pixel geometry, shading
    flow.py      exact forward flow with occlusion (shadow rays), static flow from depth
    sequence.py  seed -> plan (camera, poses, scene) -> frames with ground truth
    writer.py    MVOFormer's training layout ({split}_img, {split}_flow_sea, {split}_pose, ...)
    clip.py      a small video + TUM / TartanAir ground truth sample
    __main__.py  python -m mvoformer.models.synthetic --out DIR --sequences N --frames M --size HxW --seed S

Poses leave this package camera-to-world; ``SequencePlan.poses_ned`` and every pose file MVOFormer reads
are in TartanAir's NED camera frame (x forward, y right, z down), via ``runtime.geometry.camera_to_ned``.
"""
