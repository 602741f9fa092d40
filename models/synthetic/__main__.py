"""Generate a synthetic training set in MVOFormer's layout (see ``writer.py``).

    python -m mvoformer.models.synthetic --out DIR --sequences N --frames M --size HxW[,HxW...] --seed S
        [--split train] [--kinds driving,handheld,aerial] [--supersample 1] [--fps 10] [--no-depth] [--no-masks]
"""

from __future__ import annotations

import argparse
import sys
import time

from .camera import MotionKind
from .writer import write_dataset


def _sizes(text: str) -> list[tuple[int, int]]:
    sizes = []
    for item in text.split(","):
        try:
            h, w = (int(v) for v in item.lower().split("x"))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--size must look like 240x320 (height x width) or a comma list of those, got '{text}'") from None
        if h < 16 or w < 16:
            raise argparse.ArgumentTypeError(f"--size must be at least 16x16, got '{item}'")
        sizes.append((h, w))
    return sizes


def _kinds(text: str) -> list[MotionKind]:
    try:
        return [MotionKind(k.strip()) for k in text.split(",") if k.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--kinds takes a comma list of {', '.join(k.value for k in MotionKind)}, got '{text}'") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mvoformer.models.synthetic", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="dataset root (the training config's path)")
    p.add_argument("--sequences", type=int, default=3)
    p.add_argument("--frames", type=int, default=200, help="frames per sequence")
    p.add_argument("--size", type=_sizes, default=[(240, 320)], help="HxW, or a comma list cycled over sequences")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--split", default="train", help="folder prefix: train or test")
    p.add_argument("--kinds", type=_kinds, default=list(MotionKind), help="comma list, cycled over sequences")
    p.add_argument("--supersample", type=int, default=1, help="s x s samples per pixel for the images")
    p.add_argument("--fps", type=float, default=10.0)
    p.add_argument("--no-depth", action="store_true", help="skip {split}_depth")
    p.add_argument("--no-masks", action="store_true", help="skip {split}_mask and {split}_dynamic")
    args = p.parse_args(argv)
    if args.sequences < 1 or args.frames < 2:
        p.error(f"need --sequences >= 1 and --frames >= 2, got {args.sequences} and {args.frames}")
    start = time.perf_counter()
    names = write_dataset(args.out, args.sequences, args.frames, args.size, args.seed, args.split, args.kinds,
                          args.supersample, not args.no_depth, not args.no_masks, args.fps,
                          progress=lambda msg: print(msg, flush=True))
    total = args.sequences * args.frames
    print(f"wrote {len(names)} sequences, {total} frames, to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
