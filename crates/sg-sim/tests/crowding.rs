//! The walking presets crowd the view as the real fr3 walking sequences do: the shared data's
//! description has two people "often covering half of the image or more"
//! (`shared/data/README.md`). Measured on the rendered instance labels, with the real fr3
//! camera paths when the shared data is present; and the walkers never pass through the camera.

use sg_sim::{Crowd, Preset, SimOptions, Simulation};

const WALKING: [Preset; 4] = [
    Preset::WalkingXyz,
    Preset::WalkingStatic,
    Preset::WalkingRpy,
    Preset::WalkingHalfsphere,
];

fn simulation(preset: Preset) -> Simulation {
    sg_testdata::require("data/trajectories/groundtruth");
    let options = SimOptions::new(preset).with_shared_dir(&sg_testdata::shared_dir());
    Simulation::new(options).expect("simulation")
}

/// Share of the image where a person is the nearest surface, every `step`-th frame.
fn person_shares(sim: &Simulation, step: usize) -> Vec<f64> {
    let labels: Vec<u16> = sim
        .people()
        .iter()
        .map(|p| u16::try_from(p.instance_id).expect("label"))
        .collect();
    (0..sim.len())
        .step_by(step)
        .map(|i| {
            let frame = sim.render_raw(i);
            let on = frame.label.iter().filter(|l| labels.contains(l)).count();
            on as f64 / frame.label.len() as f64
        })
        .collect()
}

/// Every walking preset's people cover a median of at least 18% of the image (the light crowd:
/// 12-16%), and over the four presets a quarter of the image or more in at least 40% of the
/// frames. Half the image, which fr3 often shows, is not reached (at most 42-46%): two walkers
/// kept within the sensor's range cannot cover it.
#[test]
fn walking_presets_have_people_covering_large_parts_of_the_view() {
    let mut pooled = Vec::new();
    for preset in WALKING {
        let sim = simulation(preset);
        let mut shares = person_shares(&sim, 15);
        shares.sort_by(f64::total_cmp);
        let median = shares[shares.len() / 2];
        let quarter = shares.iter().filter(|&&s| s >= 0.25).count() as f64 / shares.len() as f64;
        eprintln!(
            "{}: {} frames, median share {median:.3}, >= 25% in {quarter:.2}, max {:.3}",
            preset.name(),
            shares.len(),
            shares[shares.len() - 1]
        );
        assert!(
            median >= 0.18,
            "{}: people cover a median {median:.3} of the image",
            preset.name()
        );
        pooled.extend(shares);
    }
    let quarter = pooled.iter().filter(|&&s| s >= 0.25).count();
    eprintln!("pooled: >= 25% in {quarter} of {} frames", pooled.len());
    assert!(
        quarter * 5 >= pooled.len() * 2,
        "people cover a quarter of the image in {quarter} of {} frames",
        pooled.len()
    );
}

/// A walker's centre stays at least 0.65 m from the camera's floor position: the Kinect's
/// minimum range (0.5 m) plus a torso's half-depth (0.15 m), so the sensor can measure the
/// walkers as the real one could (and nobody walks through the camera).
#[test]
fn walkers_keep_clear_of_the_camera() {
    for preset in WALKING {
        let sim = simulation(preset);
        let mut nearest = (f64::INFINITY, 0, 0, [0.0; 2]);
        for i in 0..sim.len() {
            let camera = sim.scene_from_camera(i).translation.vector;
            for person in sim.people() {
                let at = person.walk_state(sim.time(i)).position;
                let d = (camera.x - at[0]).hypot(camera.y - at[1]);
                if d < nearest.0 {
                    nearest = (d, i, person.instance_id, at);
                }
            }
        }
        let (nearest, frame, id, at) = nearest;
        eprintln!(
            "{}: nearest walker {nearest:.2} m (person {id} at {at:.2?}, frame {frame})",
            preset.name()
        );
        assert!(
            nearest >= 0.65,
            "{}: a walker comes within {nearest:.2} m of the camera",
            preset.name()
        );
    }
}

#[test]
fn crowd_names_round_trip_and_unknown_is_a_clear_error() {
    for crowd in [Crowd::Fr3, Crowd::Light] {
        assert_eq!(crowd.name().parse::<Crowd>().expect("known"), crowd);
    }
    assert_eq!(Crowd::default(), Crowd::Fr3);
    let err = "dense".parse::<Crowd>().expect_err("unknown").to_string();
    assert!(err.contains("dense") && err.contains("light"), "{err}");
}

/// The light crowd keeps the farther walkers: people cover less of the view than with fr3's.
#[test]
fn light_crowd_covers_less_of_the_view() {
    let sim = simulation(Preset::WalkingXyz);
    let light = Simulation::new(SimOptions {
        crowd: Crowd::Light,
        ..sim.options().clone()
    })
    .expect("simulation");
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let (fr3, light) = (
        mean(person_shares(&sim, 30)),
        mean(person_shares(&light, 30)),
    );
    assert!(light < 0.75 * fr3, "light {light:.3} against fr3 {fr3:.3}");
}
