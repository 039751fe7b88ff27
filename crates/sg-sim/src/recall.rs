//! Scores a person detector against the simulator's own annotations: recall of the clearly
//! visible people, the share of them labelled as another class, and false persons per frame.
//!
//! Detection boxes are clipped to the image first (`[-0.5, w - 0.5] x [-0.5, h - 0.5]`, as the
//! annotations are). A *scored* person has `visible_fraction >= min_visible` and an annotated
//! (amodal, clipped) box at least `min_height` pixels high. It is *found* when a `person`
//! detection overlaps its annotated box with IoU >= `iou` (each detection counts once, best
//! score first); it is *mislabelled* when it is not found but a detection of another class
//! overlaps it so. A `person` detection is *false* when its IoU with every annotated person
//! (any visibility, annotated or visible box) is below `iou` and it lies mostly (more than half
//! of its area) outside every annotated person's box: a box on a person, however poorly
//! fitted, is a localisation error (a missed person), not a hallucinated one.

use sg_dataset::AnnotatedBox;

/// One detection as the scorer sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredBox {
    /// Class name (PASCAL VOC).
    pub class: String,
    /// Confidence.
    pub score: f64,
    /// `[x0, y0, x1, y1]` in pixels.
    pub rect: [f64; 4],
}

impl ScoredBox {
    /// From an annotation or detection in `x, y, w, h` form.
    pub fn from_annotation(a: &AnnotatedBox) -> Self {
        Self {
            class: a.class.clone(),
            score: a.score,
            rect: [a.x, a.y, a.x + a.w, a.y + a.h],
        }
    }
}

/// Criteria of the person gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecallCriteria {
    /// Smallest visible fraction of a scored person.
    pub min_visible: f64,
    /// Smallest annotated box height (pixels) of a scored person.
    pub min_height: f64,
    /// IoU a detection needs to match.
    pub iou: f64,
}

impl Default for RecallCriteria {
    fn default() -> Self {
        Self {
            min_visible: 0.6,
            min_height: 150.0,
            iou: 0.5,
        }
    }
}

/// Accumulated counts over frames.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RecallCounts {
    /// Frames scored.
    pub frames: usize,
    /// Scored people.
    pub people: usize,
    /// Scored people found as `person`.
    pub found: usize,
    /// Scored people not found but covered by a detection of another class.
    pub mislabelled: usize,
    /// `person` detections matching no annotated person.
    pub false_persons: usize,
}

impl RecallCounts {
    /// `found / people` (0 when no person was scored).
    pub fn recall(&self) -> f64 {
        ratio(self.found, self.people)
    }

    /// `mislabelled / people`.
    pub fn mislabelled_share(&self) -> f64 {
        ratio(self.mislabelled, self.people)
    }

    /// False persons per frame.
    pub fn false_per_frame(&self) -> f64 {
        ratio(self.false_persons, self.frames)
    }

    /// Adds another set of counts.
    pub fn merge(&mut self, other: &RecallCounts) {
        self.frames += other.frames;
        self.people += other.people;
        self.found += other.found;
        self.mislabelled += other.mislabelled;
        self.false_persons += other.false_persons;
    }

    /// Scores one frame: `truth` are the frame's annotations (amodal boxes, with visible
    /// fractions), `visible` the same people's visible boxes (may be empty), `detections` what
    /// the detector reported on the `image_size` (width, height) image.
    pub fn add_frame(
        &mut self,
        truth: &[AnnotatedBox],
        visible: &[AnnotatedBox],
        detections: &[ScoredBox],
        image_size: (u32, u32),
        criteria: &RecallCriteria,
    ) {
        self.frames += 1;
        let (w, h) = (f64::from(image_size.0) - 0.5, f64::from(image_size.1) - 0.5);
        let detections: Vec<ScoredBox> = detections
            .iter()
            .map(|d| ScoredBox {
                rect: [
                    d.rect[0].clamp(-0.5, w),
                    d.rect[1].clamp(-0.5, h),
                    d.rect[2].clamp(-0.5, w),
                    d.rect[3].clamp(-0.5, h),
                ],
                ..d.clone()
            })
            .collect();
        let people: Vec<&AnnotatedBox> = truth.iter().filter(|a| a.class == "person").collect();
        let mut persons: Vec<&ScoredBox> =
            detections.iter().filter(|d| d.class == "person").collect();
        persons.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut used = vec![false; persons.len()];
        for person in &people {
            let scored = person.visible_fraction.unwrap_or(0.0) >= criteria.min_visible
                && person.h >= criteria.min_height;
            if !scored {
                continue;
            }
            self.people += 1;
            let rect = ScoredBox::from_annotation(person).rect;
            let hit = persons
                .iter()
                .enumerate()
                .find(|(i, d)| !used[*i] && iou(&d.rect, &rect) >= criteria.iou);
            if let Some((i, _)) = hit {
                used[i] = true;
                self.found += 1;
            } else if detections
                .iter()
                .any(|d| d.class != "person" && iou(&d.rect, &rect) >= criteria.iou)
            {
                self.mislabelled += 1;
            }
        }
        let known: Vec<[f64; 4]> = people
            .iter()
            .copied()
            .chain(visible.iter().filter(|a| a.class == "person"))
            .map(|a| ScoredBox::from_annotation(a).rect)
            .collect();
        self.false_persons += persons
            .iter()
            .filter(|d| {
                known
                    .iter()
                    .all(|k| iou(&d.rect, k) < criteria.iou && inside_share(&d.rect, k) <= 0.5)
            })
            .count();
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// Share of `a`'s area inside `b`.
pub fn inside_share(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let area = (a[2] - a[0]).max(0.0) * (a[3] - a[1]).max(0.0);
    if area <= 0.0 {
        0.0
    } else {
        w * h / area
    }
}

/// Intersection over union of two `[x0, y0, x1, y1]` rectangles.
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 {
        0.0
    } else {
        inter / union
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(x: f64, h: f64, visible: f64) -> AnnotatedBox {
        AnnotatedBox {
            class: "person".into(),
            score: 1.0,
            x,
            y: 10.0,
            w: 80.0,
            h,
            instance_id: Some(101),
            visible_fraction: Some(visible),
        }
    }

    fn det(class: &str, x: f64, h: f64) -> ScoredBox {
        ScoredBox {
            class: class.into(),
            score: 0.9,
            rect: [x, 10.0, x + 80.0, 10.0 + h],
        }
    }

    #[test]
    fn counts_found_mislabelled_and_false() {
        let criteria = RecallCriteria::default();
        let mut c = RecallCounts::default();
        let truth = [
            person(0.0, 200.0, 0.9),
            person(200.0, 200.0, 0.9),
            person(400.0, 100.0, 1.0), // too small: not scored
            person(500.0, 200.0, 0.3), // too hidden: not scored
        ];
        let detections = [
            det("person", 2.0, 198.0),
            det("bottle", 200.0, 200.0),
            det("person", 402.0, 100.0), // matches an unscored person: not false
            det("person", 300.0, 50.0),  // nobody there: false
        ];
        c.add_frame(&truth, &[], &detections, (640, 480), &criteria);
        assert_eq!(
            c,
            RecallCounts {
                frames: 1,
                people: 2,
                found: 1,
                mislabelled: 1,
                false_persons: 1
            }
        );
        assert!((c.recall() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn detections_are_clipped_to_the_image() {
        let mut c = RecallCounts::default();
        // A person cut by the left border: annotated from x = -0.5, detected from x = -60.
        let mut truth = person(-0.5, 300.0, 1.0);
        truth.w = 60.0;
        let detection = ScoredBox {
            class: "person".into(),
            score: 0.8,
            rect: [-60.0, 10.0, 60.0, 310.0],
        };
        c.add_frame(
            &[truth],
            &[],
            &[detection],
            (640, 480),
            &RecallCriteria::default(),
        );
        assert_eq!((c.found, c.false_persons), (1, 0));
    }

    #[test]
    fn one_detection_finds_one_person() {
        let mut c = RecallCounts::default();
        let truth = [person(0.0, 200.0, 1.0), person(1.0, 200.0, 1.0)];
        c.add_frame(
            &truth,
            &[],
            &[det("person", 0.0, 200.0)],
            (640, 480),
            &RecallCriteria::default(),
        );
        assert_eq!((c.people, c.found), (2, 1));
    }
}
