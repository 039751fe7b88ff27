//! A covered lens in the whole System: frames with no image and no depth lose tracking; when
//! the view returns, tracking resumes in the same map (no new segment) within a few frames.
//! The System enables relocalisation (bundled ORB vocabulary, keyframe database); on this slow
//! sg-sim camera the tracker's lost branch (search around the last pose and reference
//! keyframe) already finds the map, so the frame is not relocalised: the relocalisation path
//! itself is checked in sg-tracking's `tests/reloc_fr1_xyz.rs` (30 blank fr1_xyz frames).

use std::sync::Arc;

use sg_detect::RgbImage;
use sg_geometry::RgbdCameraSettings;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_slam::system::{System, SystemSettings};
use sg_tracking::TrackingState;

const FRAMES: usize = 130;
const BLANK: std::ops::Range<usize> = 30..90;

#[test]
fn tracking_resumes_in_the_same_map_after_blank_frames() {
    let options = SimOptions {
        frames: Some(FRAMES),
        seed: 5,
        ..SimOptions::new(Preset::Static)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    let sim = Simulation::new(options).expect("simulation");
    let camera = RgbdCameraSettings {
        camera: *sim.camera(),
        ..RgbdCameraSettings::tum_freiburg3()
    };
    let mut system = System::new(SystemSettings::new(camera), None).expect("system starts");
    let mut states = Vec::new();
    for index in 0..sim.len() {
        let frame = sim.frame(index);
        let (rgb, depth) = if BLANK.contains(&index) {
            (
                RgbImage::new(frame.rgb.width(), frame.rgb.height()),
                vec![0u16; frame.depth.as_raw().len()],
            )
        } else {
            (frame.rgb, frame.depth.into_raw())
        };
        let record = system
            .track(index as u64, frame.timestamp, Arc::new(rgb), depth)
            .expect("frame tracked or reported lost, never an error");
        states.push((
            record.report.state,
            record.report.relocalised.is_some(),
            record.report.new_segment,
        ));
    }
    let first_back = BLANK.end;
    let resumed = (first_back..FRAMES)
        .find(|&i| states[i].0 == TrackingState::Ok)
        .expect("tracking resumes after the blank frames");
    println!("states around the gap: {:?}", &states[BLANK.start - 1..]);
    assert!(
        resumed < first_back + 5,
        "resumed at frame {resumed}, {} frames after the view returned",
        resumed - first_back
    );
    println!(
        "resumed at frame {resumed}; relocalised frames after the gap: {}",
        states[first_back..].iter().filter(|s| s.1).count()
    );
    assert!(
        states[1..].iter().all(|s| !s.2),
        "no new map segment was started"
    );
    assert!(
        states[resumed..].iter().all(|s| s.0 == TrackingState::Ok),
        "every frame after the resumption is tracked"
    );
    let dir = sg_testdata::scratch_dir("system-relocalisation");
    let summary = system.shutdown(&dir, None, None).expect("outputs written");
    assert_eq!(summary.frames, FRAMES);
}
