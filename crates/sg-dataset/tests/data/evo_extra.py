#!/usr/bin/env python3
"""Generates evo_extra.json: evo's own numbers for alignments and RPE deltas beyond the six
shared expected_evo.json cases. Run with the Python of the evo venv that
../shared/tools/peer-evo.sh installs (~/.cache/sg-evo-venv/bin/python), from this directory:

    ~/.cache/sg-evo-venv/bin/python evo_extra.py ../../../../../shared/data/trajectories > evo_extra.json
"""
import copy
import json
import sys

import evo
from evo.core import metrics, sync
from evo.tools import file_interface

root = sys.argv[1]
CASES = [
    # (ground truth, estimate, alignment, rpe delta (frames), all_pairs)
    ("groundtruth/fr1_xyz.txt", "estimates/fr1_xyz-rgbdslam.txt", "sim3", 1, True),
    ("groundtruth/fr1_xyz.txt", "estimates/fr1_xyz-rgbdslam.txt", "none", 10, True),
    ("groundtruth/fr1_xyz.txt", "estimates/fr1_xyz-rgbdslam.txt", "se3", 10, False),
    ("groundtruth/fr3_walking_rpy.txt", "estimates/fr3_walking_rpy-dynaslam.txt", "sim3", 5, True),
    ("groundtruth/fr3_walking_halfsphere.txt", "estimates/fr3_walking_halfsphere-dynaslam.txt", "none", 30, False),
]


def stats(metric, data):
    metric.process_data(data)
    return {k: float(v) for k, v in metric.get_all_statistics().items()}


out = {"meta": {"tool": "evo " + evo.__version__, "association_max_diff_s": 0.01,
                "generator": "crates/sg-dataset/tests/data/evo_extra.py"}, "cases": []}
for gt, est, alignment, delta, all_pairs in CASES:
    ref = file_interface.read_tum_trajectory_file(f"{root}/{gt}")
    traj = file_interface.read_tum_trajectory_file(f"{root}/{est}")
    ref, traj = sync.associate_trajectories(ref, traj, max_diff=0.01)
    if alignment != "none":
        traj.align(ref, correct_scale=(alignment == "sim3"))
    data = (ref, traj)
    case = {"groundtruth": gt, "estimate": est, "alignment": alignment, "delta_frames": delta,
            "all_pairs": all_pairs, "pairs": ref.num_poses}
    case["ape_translation"] = stats(metrics.APE(metrics.PoseRelation.translation_part), data)
    rpe_t = metrics.RPE(metrics.PoseRelation.translation_part, delta, metrics.Unit.frames, all_pairs=all_pairs)
    case["rpe_translation"] = stats(rpe_t, copy.deepcopy(data))
    case["rpe_pairs"] = len(rpe_t.error)
    rpe_r = metrics.RPE(metrics.PoseRelation.rotation_angle_deg, delta, metrics.Unit.frames, all_pairs=all_pairs)
    case["rpe_rotation_deg"] = stats(rpe_r, copy.deepcopy(data))
    out["cases"].append(case)
json.dump(out, sys.stdout, indent=1)
print()
