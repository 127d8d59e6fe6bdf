//! Passive gaits wherever they exist. A mid-stance symmetric shooting written here (its own
//! Newton on half steps through the simulator's public `stance_to_apex`, not the search's
//! code) over a grid of edited robots; wherever it finds a symmetric gait with a flight, the
//! one search (`PoincareMap::atlas`, what `stride gaits` runs) must have a family covering
//! that gait's speed and return a periodic gait there. Then the CLI at k = 4000 N/m.

use crate::common::stride;
use std::f64::consts::PI;
use stride::gaits::atlas::AtlasOptions;
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::{Hybrid as Biped, Model, Params, PoincareMap as BipedMap};

fn search_robot(p: Params) -> Biped {
    let mut b = Biped::new(Model::new(p));
    b.limits.min_normal_fraction = f64::NEG_INFINITY;
    b
}

fn wrap(a: f64) -> f64 {
    a - 2.0 * PI * (a / (2.0 * PI)).round()
}

/// The apex residual of the shot from mid-stance `(π/2, q2m, b)` with rates `(q̇1, q̇2, 0)`:
/// at the flight's apex the legs must mirror about the vertical (their absolute angles add up
/// to π) and turn at the same rate (q̇2 = 0).
fn apex_residual(robot: &Biped, q2m: f64, qd1: f64, u: [f64; 2]) -> Option<[f64; 2]> {
    let q = nalgebra::Vector3::new(PI / 2.0, q2m, u[0]);
    let qd = nalgebra::Vector3::new(qd1, u[1], 0.0);
    let a = robot.stance_to_apex(q, qd).ok()?;
    let (fq, fqd) = a.apex;
    Some([wrap(2.0 * fq[0] + fq[1] - PI), fqd[1]])
}

/// A symmetric gait of `robot` by this test's own shooting: its section state, or `None`.
fn own_symmetric_gait(robot: &Biped, b0: f64) -> Option<Vec<f64>> {
    for q2m in [0.0, PI] {
        for qd1 in [-1.0, -1.6, -2.4] {
            for bf in [0.45, 0.75] {
                for qd2 in [-8.0, -2.0, 2.0, 8.0, 14.0, 24.0] {
                    let mut u = [bf * b0, qd2];
                    for _ in 0..25 {
                        let Some(r) = apex_residual(robot, q2m, qd1, u) else {
                            break;
                        };
                        if r[0].abs() + r[1].abs() < 1e-11 {
                            let q = nalgebra::Vector3::new(PI / 2.0, q2m, u[0]);
                            let qd = nalgebra::Vector3::new(qd1, u[1], 0.0);
                            let a = robot.stance_to_apex(q, qd).ok()?;
                            let (tq, tqd) = a.takeoff;
                            // the mirror image of the takeoff, time reversed: the touchdown
                            return Some(vec![PI - tq[0], wrap(-tq[1]), tqd[0], tqd[1], -tqd[2]]);
                        }
                        // Newton with a forward-difference Jacobian
                        let mut j = [[0.0; 2]; 2];
                        let mut ok = true;
                        for k in 0..2 {
                            let h = 1e-7 * u[k].abs().max(1.0);
                            let mut up = u;
                            up[k] += h;
                            match apex_residual(robot, q2m, qd1, up) {
                                Some(ru) => {
                                    j[0][k] = (ru[0] - r[0]) / h;
                                    j[1][k] = (ru[1] - r[1]) / h;
                                }
                                None => ok = false,
                            }
                        }
                        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                        if !ok || det.abs() < 1e-300 {
                            break;
                        }
                        let du0 = -(j[1][1] * r[0] - j[0][1] * r[1]) / det;
                        let du1 = -(-j[1][0] * r[0] + j[0][0] * r[1]) / det;
                        // damped: at most a tenth of b0 and 5 rad/s per step
                        let s = (du0.abs() / (0.1 * b0)).max(du1.abs() / 5.0).max(1.0);
                        u = [u[0] + du0 / s, u[1] + du1 / s];
                        if !(u[0] > 0.0 && u[0] < b0) {
                            break;
                        }
                    }
                }
            }
        }
    }
    None
}

/// For each edited robot: this test's symmetric gait, and the search's gait at its speed.
/// Returns how many robots had a symmetric gait with a flight.
fn check_grid(edits: &[(&str, f64)]) -> usize {
    let mut found = 0;
    for &(name, value) in edits {
        let mut p = Params::default();
        match name {
            "k" => p.k = value,
            "m" => p.m *= value,
            "m_h" => p.m_h *= value,
            "a" => p.a *= value,
            "b0" => p.b0 *= value,
            _ => unreachable!(),
        }
        let b0 = p.b0;
        let robot = search_robot(p);
        let map = BipedMap::new(&robot);
        let Some(x) = own_symmetric_gait(&robot, b0) else {
            continue;
        };
        let step = map.apply(&x).expect("the symmetric gait steps");
        // the angles modulo a turn (the touchdown's relabeling may add one)
        let miss = step
            .x_next
            .iter()
            .zip(&x)
            .enumerate()
            .map(|(i, (a, b))| if i < 2 { wrap(a - b) } else { a - b })
            .map(|d| d * d)
            .sum::<f64>()
            .sqrt();
        // to the integration's accuracy over a long flight: the search's gait is checked to 1e-9
        assert!(
            miss < 1e-4,
            "{name} {value}: own gait not periodic: {miss:e}"
        );
        if step.flight_duration <= 1e-3 {
            continue;
        }
        found += 1;
        let opts = SearchOptions::default();
        let atlas = map.atlas(&AtlasOptions::default(), &opts, Vec::new(), |_| {});
        let v = step.speed;
        assert!(
            atlas.families.iter().any(|f| {
                let (lo, hi) = f.range();
                lo - 1e-6 <= v && v <= hi + 1e-6
            }),
            "{name} {value}: no family covers the symmetric gait's {v} m/s: {:?}",
            atlas.families.iter().map(|f| f.range()).collect::<Vec<_>>()
        );
        let (g, _) = map
            .gait_on_atlas(&atlas, v, &opts)
            .unwrap_or_else(|| panic!("{name} {value}: no gait at {v} m/s on the families"));
        let again = map.apply(&g.x).unwrap();
        let miss = stride::sim::deviation::dist(&again.x_next, &g.x);
        assert!(
            miss <= 1e-9,
            "{name} {value}: the gait at {v} is off by {miss:e}"
        );
        assert!((again.speed - v).abs() < 1e-9);
    }
    found
}

#[test]
fn every_symmetric_gait_over_the_springs_lies_on_a_family_of_the_search() {
    let ks = [500.0, 1000.0, 2000.0, 4000.0, 8000.0, 16000.0, 30000.0];
    let edits: Vec<(&str, f64)> = ks.iter().map(|&k| ("k", k)).collect();
    let found = check_grid(&edits);
    assert!(
        found >= 3,
        "the test's own shooting found only {found} symmetric gaits"
    );
}

#[test]
fn every_symmetric_gait_over_masses_and_lengths_lies_on_a_family_of_the_search() {
    let edits = [
        ("m", 0.5),
        ("m", 1.5),
        ("m_h", 0.5),
        ("m_h", 1.5),
        ("a", 0.8),
        ("a", 1.2),
        ("b0", 0.8),
        ("b0", 1.2),
    ];
    let found = check_grid(&edits);
    assert!(
        found >= 3,
        "the test's own shooting found only {found} symmetric gaits"
    );
}

#[test]
fn at_a_stiff_spring_gait_and_gaits_find_running_past_the_old_two_second_cap() {
    let (code, out, err) = stride(&["gait", "--param", "k=4000", "--speed", "1.5", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["speed"].as_f64().unwrap() - 1.5).abs() < 1e-9);
    assert!(v["flight_duration"].as_f64().unwrap() > 0.0);
    assert!(v["min_leg_length"].as_f64().unwrap() > 0.05);
    assert!(v["residual"].as_f64().unwrap() <= 1e-9);
    assert!(v["origin"]["found_by"].is_string(), "{}", v["origin"]);

    let (code, out, err) = stride(&["gaits", "--param", "k=4000", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let families = v["families"].as_array().unwrap();
    let running_fast = families
        .iter()
        .flat_map(|f| f["gaits"].as_array().unwrap())
        .any(|g| {
            g["speed"].as_f64().unwrap() > 2.04
                && g["flight_duration"].as_f64().unwrap() > 0.0
                && g["min_leg_length"].as_f64().unwrap() > 0.05
        });
    assert!(
        running_fast,
        "no running gait past 2.04 m/s in {families:?}"
    );
    // every family says why it ends, in words
    for f in families {
        for e in f["ends"].as_array().unwrap() {
            assert!(e["why"].as_str().is_some_and(|s| !s.is_empty()));
        }
    }
}

#[test]
fn the_symmetric_seeds_find_the_default_robots_family_and_its_mirror_image() {
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let m = map.mirror().expect("the paper's robot mirrors");
    assert_eq!(m.odd, [true, true, false]);
    let gaits = map.symmetric_gaits(&Default::default(), &SearchOptions::default());
    // forward and backward running at the same energy, each periodic
    assert!(gaits.iter().any(|g| g.step.speed > 2.6));
    assert!(gaits.iter().any(|g| g.step.speed < -2.6));
    for g in &gaits {
        let s = map.apply(&g.x).unwrap();
        assert!(stride::sim::deviation::dist(&s.x_next, &g.x) < 1e-8);
    }
}

#[test]
fn a_gait_file_is_followed_through_a_parameter_change_and_a_wrong_file_is_refused() {
    let dir = std::env::temp_dir().join(format!("stride-follow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("gait.json");
    let (code, out, err) = stride(&["gait", "--json"]);
    assert_eq!(code, 0, "{err}");
    std::fs::write(&file, &out).unwrap();
    let f = file.to_str().unwrap();
    let (code, out, err) = stride(&["gait", "--param", "k=1300", "--follow", f, "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["origin"]["found_by"], "followed", "{}", v["origin"]);
    // the followed gait keeps the file's speed and is periodic for the edited robot
    assert!((v["speed"].as_f64().unwrap() - 3.0).abs() < 1e-9);
    assert!(v["residual"].as_f64().unwrap() <= 1e-9);
    assert_eq!(v["settings"]["params"]["k"].as_f64(), Some(1300.0));
    // a gait of another model, and a file that is not a gait, are refused with the reason
    let (code, _, err) = stride(&["gait", "--model", "torso_biped", "--follow", f]);
    assert_eq!(code, 2);
    assert!(err.contains("not of `torso_biped`"), "{err}");
    let junk = dir.join("junk.json");
    std::fs::write(&junk, "{\"settings\": {\"model\": \"telescopic_biped\"}}").unwrap();
    let (code, _, err) = stride(&["gait", "--follow", junk.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("no finite number at settings.params"), "{err}");
}
