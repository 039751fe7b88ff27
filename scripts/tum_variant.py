#!/usr/bin/env python3
"""Builds a variant of a TUM-layout RGB-D sequence for tracking benchmarks, without copying
images (rgb/ and depth/ are symlinked):

  speed K      every K-th frame of rgb.txt and depth.txt (the sequence at K times its speed);
  passes N     the sequence played N times in a row: each pass's timestamps (rgb, depth and
               ground truth) shifted past the end of the one before by the sequence's length
               plus 0.5 s, so the camera jumps from the last pose back to the first at each
               seam; groundtruth_passK.txt holds pass K's ground truth alone, for an ATE per
               pass ("sg-slam eval groundtruth_pass2.txt CameraTrajectory.txt");
  kidnap A B C frames 0..A, then frames B..C again (timestamps shifted past the end), a jump
               back into a mapped part; groundtruth_pass1/2.txt as above.

Usage: tum_variant.py SEQUENCE OUT speed K | passes N | kidnap A B C
"""
import os
import sys


def read_list(path):
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith('#') or not line.strip():
                continue
            fields = line.split()
            rows.append((float(fields[0]), fields[1:]))
    return rows


def write_list(path, rows, header):
    with open(path, 'w') as f:
        f.write('# %s\n' % header)
        for t, rest in rows:
            f.write('%.6f %s\n' % (t, ' '.join(rest)))


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    src, dst, kind = sys.argv[1], sys.argv[2], sys.argv[3]
    args = [int(a) for a in sys.argv[4:]]
    for name in ('rgb.txt', 'depth.txt'):
        if not os.path.isfile(os.path.join(src, name)):
            sys.exit('%s: no %s' % (src, name))
    rgb = read_list(os.path.join(src, 'rgb.txt'))
    depth = read_list(os.path.join(src, 'depth.txt'))
    gt_path = os.path.join(src, 'groundtruth.txt')
    gt = read_list(gt_path) if os.path.isfile(gt_path) else []
    if os.path.exists(dst) and os.listdir(dst):
        sys.exit('%s exists and is not empty' % dst)
    os.makedirs(dst, exist_ok=True)
    for d in ('rgb', 'depth'):
        os.symlink(os.path.abspath(os.path.join(src, d)), os.path.join(dst, d))
    out = lambda name: os.path.join(dst, name)
    if kind == 'speed':
        k = args[0]
        write_list(out('rgb.txt'), rgb[::k], 'every %d-th frame of %s' % (k, src))
        write_list(out('depth.txt'), depth[::k], 'every %d-th frame of %s' % (k, src))
        write_list(out('groundtruth.txt'), gt, 'ground truth of %s' % src)
        return
    if kind == 'passes':
        t0, t1 = rgb[0][0], rgb[-1][0]
        shift = (t1 - t0) + 0.5
        spans = [(k * shift, rgb, depth, (t0, t1)) for k in range(args[0])]
    elif kind == 'kidnap':
        a, b, c = args
        t_end = rgb[a - 1][0]
        shift = t_end + 0.5 - rgb[b][0]
        spans = [(0.0, rgb[:a], depth[:a], (rgb[0][0], t_end)),
                 (shift, rgb[b:c], depth[b:c], (rgb[b][0], rgb[c - 1][0]))]
    else:
        sys.exit('unknown variant %r (speed, passes, kidnap)' % kind)
    all_rgb, all_depth, all_gt = [], [], []
    for k, (s, r, d, (start, end)) in enumerate(spans):
        all_rgb += [(t + s, rest) for t, rest in r]
        all_depth += [(t + s, rest) for t, rest in d]
        # Depth may start a little before the first colour image: keep its pass whole.
        part = [(t + s, rest) for t, rest in gt if start - 0.05 <= t <= end + 0.05]
        all_gt += part
        write_list(out('groundtruth_pass%d.txt' % (k + 1)), part, 'pass %d' % (k + 1))
    write_list(out('rgb.txt'), all_rgb, '%s of %s' % (kind, src))
    write_list(out('depth.txt'), all_depth, '%s of %s' % (kind, src))
    write_list(out('groundtruth.txt'), all_gt, '%s of %s' % (kind, src))


if __name__ == '__main__':
    main()
