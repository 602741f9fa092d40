#!/usr/bin/env bash
# Issue 12 on an accelerator machine, in one go: the GPU parity tests, then the fps benchmark of the full
# model (480x640, Sea-RAFT S + DINOv3 ViT-S+/16 + the pose network, flow included) at fp32 and fp16 on CUDA
# and at fp32, fp16 and int8 on TensorRT, each with its CPU, GPU and versions recorded.
#
# Needs: an NVIDIA GPU; onnxruntime-gpu installed instead of onnxruntime (the CUDA and, for the TensorRT
# rows, the TensorRT provider: `pip uninstall -y onnxruntime && pip install onnxruntime-gpu`, TensorRT
# libraries on the library path); this checkout installed with its torch extra (CPU torch is enough: the
# exports run on the CPU); ../shared/data beside the checkout (the calibration clip). Run from anywhere:
#
#   bash benchmarks/gpu_check.sh            # results under benchmarks/results/gpu_<date>/
#   PAIRS=10 bash benchmarks/gpu_check.sh   # a shorter run
#
# The paper's 32 FPS excludes the flow network; the target here is the whole model above it, end to end.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${OUT:-benchmarks/results/gpu_$(date +%F)}"
PAIRS="${PAIRS:-30}"
mkdir -p "$OUT"

nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee "$OUT/machine.txt"
python - <<'PY' | tee -a "$OUT/machine.txt"
import sys
import onnxruntime as ort
from mvoformer.runtime.machine import cpu_flags, cpu_model
providers = ort.get_available_providers()
print(f"onnxruntime {ort.__version__}: {', '.join(providers)}; CPU {cpu_model()} ({', '.join(cpu_flags())})")
if "CUDAExecutionProvider" not in providers:
    sys.exit("error: this onnxruntime has no CUDAExecutionProvider (install onnxruntime-gpu)")
PY
HAS_TRT=$(python -c "import onnxruntime as o; print(int('TensorrtExecutionProvider' in o.get_available_providers()))")

echo "== parity on the GPU (tests/gpu)"
python -m pytest -q tests/gpu -rs -s 2>&1 | tee "$OUT/parity.txt"

echo "== fps, CUDA: fp32 and fp16 (I/O binding between the graphs)"
python -m benchmarks.fps --device cuda --precision fp32,fp16 --pairs "$PAIRS" --skip-torch --no-probes \
    --json "$OUT/fps_cuda.json" | tee "$OUT/fps_cuda.md"
if [ "$HAS_TRT" = 1 ]; then
    echo "== fps, TensorRT: fp32, fp16 and int8 (engines cached under ~/.cache/mvoformer/tensorrt)"
    python -m benchmarks.fps --device tensorrt --precision fp32,fp16,int8 --int8-all --pairs "$PAIRS" --skip-torch \
        --no-probes --json "$OUT/fps_tensorrt.json" | tee "$OUT/fps_tensorrt.md"
fi

python - "$OUT" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
for path in sorted(out.glob("fps_*.json")):
    rec = json.loads(path.read_text())
    rows = {"fp32": rec["ort"], **{p: r["ort"] for p, r in (rec.get("precisions") or {}).items()}}
    for precision, side in rows.items():
        fps = 1000.0 / side["end_to_end"]["median_ms"]
        verdict = "above" if fps > 32 else "below"
        print(f"{rec['device']} {precision}: {fps:.1f} FPS end to end (median), {verdict} the paper's 32 FPS "
              f"(which excludes the flow network); GPU {rec['machine'].get('gpu_model')}")
PY
