"""A plain-text table of an evaluation summary (the dict of `evaluate`)."""

from __future__ import annotations

from mvoformer.runtime.evaluation.statistics import STATISTICS


def _row(label: str, stats: dict) -> str:
    return f"{label:<16}" + "".join(f" {stats[k]:>13.6f}" for k in STATISTICS)


def format_table(summary: dict, est_name: str = "estimate", gt_name: str = "ground truth") -> str:
    """Lines: what was matched and aligned, then rmse/mean/median/std/min/max/sse per metric."""
    s = summary
    if s["association"] == "timestamps":
        how = f"by timestamp, max diff {s['t_max_diff']:g} s"
    else:
        how = "by index"
    align = s["alignment"]
    scale = f", scale {align['scale']:.6f}" if align["method"] == "sim3" else ""
    lines = [
        f"estimate:      {est_name} ({s['est_poses']} poses)",
        f"ground truth:  {gt_name} ({s['gt_poses']} poses, path {s['gt_path_length']:.3f} m)",
        f"matched:       {s['matched']} pose pairs ({how})",
        f"alignment:     {align['method']}{scale}" + (", per-frame GT scale (TartanVO)" if s["tartanvo_scale"] else ""),
        "",
        f"{'':<16}" + "".join(f" {k:>13}" for k in STATISTICS),
        _row("ATE (m)", s["ate"]),
        _row("rotation (deg)", s["rotation_deg"]),
    ]
    if s["rpe"] is not None:
        r = s["rpe"]
        lines += [_row("RPE trans (m)", r["trans"]), _row("RPE rot (deg)", r["rot_deg"]),
                  f"RPE pairs:     {r['pairs']} (delta {r['delta']:g} {r['delta_unit']}, "
                  f"{'on the aligned estimate' if r['aligned'] else 'unaligned, as evo_rpe'})"]
    if s["kitti"] is not None:
        k = s["kitti"]
        lines.append(f"KITTI:         t_rel {k['t_rel_percent']:.4f} %, r_rel {k['r_rel_deg_per_100m']:.4f} deg/100 m "
                     f"({k['segments']} segments of 100..800 m)")
    lines += [f"warning:       {w}" for w in s["warnings"]]
    return "\n".join(lines)
