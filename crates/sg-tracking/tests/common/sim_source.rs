//! An sg-sim sequence rendered once into memory and replayed as a
//! [`FrameSource`](sg_tracking::rejection::FrameSource), shared by the rejection tests and the
//! ablation example (`#[path]`-included by both).

#![allow(dead_code)]

use std::sync::Arc;

use sg_dataset::Annotations;
use sg_detect::{AnnotationDetector, ClassTable, Detector};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::RgbdCameraSettings;
use sg_sim::{Crowd, Preset, SimOptions, Simulation};
use sg_tracking::rejection::{
    DegradeSettings, DegradedDetector, FrameSource, RejectionResult, RunOutput, SourceFrame,
};
use sg_tracking::DepthImage;

/// A rendered sg-sim sequence held in memory (rendered once, replayed per mode). Its
/// annotations are the visible (modal) boxes, as a real detector reports them.
pub struct SimSource {
    /// The frames.
    pub frames: Vec<SourceFrame>,
    /// The exact annotations.
    pub annotations: Annotations,
    /// Ground-truth trajectory.
    pub groundtruth: Trajectory,
    /// Camera settings.
    pub camera: RgbdCameraSettings,
}

impl SimSource {
    /// Renders `frames` frames of `preset` with `seed` (0: the preset's full length).
    pub fn render(preset: Preset, frames: usize, seed: u64) -> Self {
        Self::render_crowd(preset, frames, seed, Crowd::default())
    }

    /// [`SimSource::render`] with the walkers of `crowd`.
    pub fn render_crowd(preset: Preset, frames: usize, seed: u64, crowd: Crowd) -> Self {
        let options = SimOptions {
            frames: (frames > 0).then_some(frames),
            seed,
            crowd,
            ..SimOptions::new(preset)
        }
        .with_shared_dir(&sg_testdata::shared_dir());
        let sim = Simulation::new(options).expect("simulation builds");
        let camera = *sim.camera();
        let mut annotations = Annotations::new(camera.width, camera.height);
        let mut out = Vec::with_capacity(sim.len());
        for index in 0..sim.len() {
            let frame = sim.frame(index);
            annotations
                .insert(frame.timestamp, frame.visible_detections())
                .expect("annotations insert");
            let depth = DepthImage::new(
                frame.depth.width(),
                frame.depth.height(),
                frame.depth.into_raw(),
            )
            .expect("depth");
            out.push(SourceFrame {
                timestamp: frame.timestamp,
                rgb: Arc::new(frame.rgb),
                depth,
                dynamic_mask: Some(frame.dynamic_mask),
            });
        }
        let settings = RgbdCameraSettings {
            camera,
            ..RgbdCameraSettings::tum_freiburg3()
        };
        Self {
            frames: out,
            annotations,
            groundtruth: sim.groundtruth(),
            camera: settings,
        }
    }

    /// The annotation detector degraded with `seed` (10% persons missed, 5 px jitter).
    pub fn detector(&self, seed: u64) -> Box<dyn Detector> {
        let exact =
            AnnotationDetector::new(self.annotations.clone(), ClassTable::voc()).expect("detector");
        Box::new(DegradedDetector::new(
            exact,
            DegradeSettings {
                seed,
                ..DegradeSettings::default()
            },
        ))
    }

    /// ATE RMSE of a run against the ground truth.
    pub fn ate(&self, output: &RunOutput) -> f64 {
        output.ate(&self.groundtruth).expect("evaluation")
    }
}

impl FrameSource for SimSource {
    fn len(&self) -> usize {
        self.frames.len()
    }
    fn frame(&mut self, index: usize) -> RejectionResult<SourceFrame> {
        Ok(self.frames[index].clone())
    }
}
