//! The quadtree distribution of FAST corners over a pyramid level (ORB-SLAM2's
//! `DistributeOctTree`; see [`super::orb`]'s module docs, step 4).

/// A FAST corner on one level, before distribution.
#[derive(Debug, Clone, Copy)]
pub(super) struct Corner {
    pub(super) x: f32,
    pub(super) y: f32,
    pub(super) response: f32,
}

/// A quadtree node over a rectangle; its corner indices are `members[start..end]` of the
/// tree's shared index buffer.
#[derive(Clone, Copy)]
struct Node {
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    start: usize,
    end: usize,
}

impl Node {
    fn len(&self) -> usize {
        self.end - self.start
    }

    fn can_split(&self) -> bool {
        self.len() > 1 && (self.x1 - self.x0) > 1.0 && (self.y1 - self.y0) > 1.0
    }

    /// The non-empty children (top-left, top-right, bottom-left, bottom-right) into `out`; the
    /// node's members are regrouped in place by child (in their order), `scratch` a buffer.
    fn split_into(
        self,
        corners: &[Corner],
        members: &mut [u32],
        scratch: &mut Vec<u32>,
        out: &mut Vec<Node>,
    ) {
        let xm = 0.5 * (self.x0 + self.x1);
        let ym = 0.5 * (self.y0 + self.y1);
        let span = &mut members[self.start..self.end];
        let child_of = |i: u32| {
            let c = &corners[i as usize];
            usize::from(c.x >= xm) + 2 * usize::from(c.y >= ym)
        };
        let mut counts = [0usize; 4];
        for &i in span.iter() {
            counts[child_of(i)] += 1;
        }
        let mut offsets = [0usize; 4];
        for k in 1..4 {
            offsets[k] = offsets[k - 1] + counts[k - 1];
        }
        scratch.clear();
        scratch.extend_from_slice(span);
        let mut fill = offsets;
        for &i in scratch.iter() {
            let k = child_of(i);
            span[fill[k]] = i;
            fill[k] += 1;
        }
        let bounds = [
            (self.x0, xm, self.y0, ym),
            (xm, self.x1, self.y0, ym),
            (self.x0, xm, ym, self.y1),
            (xm, self.x1, ym, self.y1),
        ];
        for (k, &(x0, x1, y0, y1)) in bounds.iter().enumerate() {
            if counts[k] > 0 {
                let start = self.start + offsets[k];
                out.push(Node {
                    x0,
                    x1,
                    y0,
                    y1,
                    start,
                    end: start + counts[k],
                });
            }
        }
    }
}

/// Distributes corners over `[x0, x1) x [y0, y1)` with a quadtree and keeps at most `target`
/// of them, the strongest of each node. Deterministic (ties broken by index).
pub(super) fn distribute_quadtree(
    corners: &[Corner],
    (x0, x1, y0, y1): (f32, f32, f32, f32),
    target: usize,
) -> Vec<usize> {
    if corners.is_empty() || target == 0 {
        return Vec::new();
    }
    let width = (x1 - x0).max(1.0);
    let height = (y1 - y0).max(1.0);
    let initial = ((width / height).round() as usize).max(1);
    let step = width / initial as f32;
    // The initial columns' members, grouped by column in corner order.
    let column_of = |c: &Corner| (((c.x - x0) / step) as usize).min(initial - 1);
    let mut counts = vec![0usize; initial];
    for c in corners {
        counts[column_of(c)] += 1;
    }
    let mut starts = vec![0usize; initial + 1];
    for k in 0..initial {
        starts[k + 1] = starts[k] + counts[k];
    }
    let mut members = vec![0u32; corners.len()];
    let mut fill = starts.clone();
    for (i, c) in corners.iter().enumerate() {
        let k = column_of(c);
        members[fill[k]] = i as u32;
        fill[k] += 1;
    }
    let mut nodes: Vec<Node> = (0..initial)
        .filter(|&k| counts[k] > 0)
        .map(|k| Node {
            x0: x0 + step * k as f32,
            x1: if k + 1 == initial {
                x1
            } else {
                x0 + step * (k + 1) as f32
            },
            y0,
            y1,
            start: starts[k],
            end: starts[k + 1],
        })
        .collect();
    let mut scratch = Vec::new();
    let mut next = Vec::with_capacity(target.max(nodes.len()) * 4);

    // Breadth-first rounds while a whole round cannot overshoot the target.
    loop {
        if nodes.len() >= target {
            break;
        }
        let splittable = nodes.iter().filter(|n| n.can_split()).count();
        if splittable == 0 {
            break;
        }
        if nodes.len() + 3 * splittable > target {
            // Finish by splitting the most populated nodes one at a time.
            while nodes.len() < target {
                let Some((best, _)) = nodes
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| n.can_split())
                    .max_by_key(|(i, n)| (n.len(), std::cmp::Reverse(*i)))
                else {
                    break;
                };
                let node = nodes.swap_remove(best);
                node.split_into(corners, &mut members, &mut scratch, &mut nodes);
            }
            break;
        }
        next.clear();
        for &node in &nodes {
            if node.can_split() {
                node.split_into(corners, &mut members, &mut scratch, &mut next);
            } else {
                next.push(node);
            }
        }
        std::mem::swap(&mut nodes, &mut next);
    }
    let strongest = |&a: &usize, &b: &usize| {
        corners[a]
            .response
            .total_cmp(&corners[b].response)
            .then(b.cmp(&a))
    };
    let mut kept: Vec<usize> = nodes
        .iter()
        .filter_map(|n| {
            members[n.start..n.end]
                .iter()
                .map(|&i| i as usize)
                .max_by(strongest)
        })
        .collect();
    if kept.len() > target {
        kept.sort_by(|a, b| strongest(b, a));
        kept.truncate(target);
    }
    kept.sort_unstable();
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadtree_spreads_and_respects_budget() {
        // A dense cluster in one corner and a sparse line elsewhere: the quadtree must keep
        // corners from both instead of only the strongest cluster.
        let mut corners = Vec::new();
        for i in 0..400 {
            corners.push(Corner {
                x: 20.0 + (i % 20) as f32,
                y: 20.0 + (i / 20) as f32,
                response: 100.0 + i as f32,
            });
        }
        for i in 0..10 {
            corners.push(Corner {
                x: 300.0 + 20.0 * i as f32,
                y: 400.0,
                response: 10.0,
            });
        }
        let kept = distribute_quadtree(&corners, (0.0, 640.0, 0.0, 480.0), 50);
        assert!(kept.len() <= 50 && kept.len() >= 40, "{}", kept.len());
        let sparse = kept.iter().filter(|&&i| i >= 400).count();
        // Picking the 50 strongest would keep none of them (all weaker than the cluster).
        assert!(sparse >= 5, "isolated corners kept: {sparse}");
        // Fewer corners than the budget: all kept.
        assert_eq!(
            distribute_quadtree(&corners[400..], (0.0, 640.0, 0.0, 480.0), 50).len(),
            10
        );
    }
}
