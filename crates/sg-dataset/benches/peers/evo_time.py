"""Peer timing: evo's Python API on the same evaluation as benches/dataset.rs
(fr3/walking_halfsphere, associate 0.01 s, SE(3) Umeyama, APE, RPE translation and rotation at
delta 1 frame, all pairs). Run with the evo venv of ../shared/tools/peer-evo.sh:

    ~/.cache/sg-evo-venv/bin/python evo_time.py ../../../../../shared/data/trajectories
"""
import sys
import time
from evo.core import metrics, sync
from evo.tools import file_interface
root = sys.argv[1]
gt = file_interface.read_tum_trajectory_file(f"{root}/groundtruth/fr3_walking_halfsphere.txt")
est = file_interface.read_tum_trajectory_file(f"{root}/estimates/fr3_walking_halfsphere-dynaslam.txt")
def run():
    r, e = sync.associate_trajectories(gt, est, max_diff=0.01)
    e.align(r)
    ape = metrics.APE(metrics.PoseRelation.translation_part); ape.process_data((r, e)); ape.get_all_statistics()
    for rel in (metrics.PoseRelation.translation_part, metrics.PoseRelation.rotation_angle_deg):
        rpe = metrics.RPE(rel, 1, metrics.Unit.frames, all_pairs=True); rpe.process_data((r, e)); rpe.get_all_statistics()
def assoc():
    sync.associate_trajectories(gt, est, max_diff=0.01)
for f, n in ((run, 20), (assoc, 50)):
    f()
    ts = []
    for _ in range(n):
        t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
    ts.sort(); print(f.__name__, "median %.3f ms" % (ts[len(ts)//2] * 1e3))
