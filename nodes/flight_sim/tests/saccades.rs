//! The saccade motor program on the 6DOF plant (open loop: a fixed heading
//! command, true rates), and the dithering measure on flights.

use flight_control::attitude::body_model;
use flight_control::{AttitudeController, ControlParams, MotorProgramParams};
use flight_sim::summary::SaccadeDetector;
use fly_plant::{AttitudeLoopDesign, FlyPlant, PlantParams, RigidBodyState, Species, Wrench};
use haltere_frames::BodyFrd;
use nalgebra::Vector3;

/// The motor program for a feedback of true rates (no delay in its model).
fn true_rates() -> MotorProgramParams {
    MotorProgramParams {
        feedback_delay_s: 0.0,
        ..Default::default()
    }
}

/// How the controller sees the body rates.
#[derive(Clone, Copy)]
enum Feedback {
    /// The true rates of the step.
    True,
    /// The mean rate of the last complete stroke (150 Hz), held until the
    /// next stroke ends: what a cycle-mean haltere decoder publishes.
    StrokeMean,
}

/// Time, heading rate about the world vertical and Euler angles (roll,
/// pitch, yaw) of a hovering fly (no gravity) whose controller is commanded
/// a fixed heading `heading_deg` at t = 0, stepped at 1 kHz over a plant at
/// 4 kHz with the Table 5-2 drag and the §5.3.3 muscle lag.
fn turn(heading_deg: f64, p: MotorProgramParams) -> (Vec<f64>, Vec<f64>, Vec<[f64; 3]>) {
    turn_with(heading_deg, p, Feedback::True)
}

fn turn_with(
    heading_deg: f64,
    p: MotorProgramParams,
    feedback: Feedback,
) -> (Vec<f64>, Vec<f64>, Vec<[f64; 3]>) {
    let sp = Species::calliphora_vicina();
    let d = sp.derive(&AttitudeLoopDesign::default()).unwrap();
    let mut pp = PlantParams::from_species(&sp, &d);
    pp.gravity_m_s2 = 0.0;
    let mut plant = FlyPlant::new(pp, RigidBodyState::default()).unwrap();
    let mut cp = ControlParams::from_derived(&sp, &d);
    cp.saccade.motor_program = p;
    let mut c = AttitudeController::new(cp, 0.0)
        .unwrap()
        .with_motor_program(body_model(&sp, &d, &p));
    let h = heading_deg.to_radians();
    let dir = Vector3::new(h.cos(), h.sin(), 0.0);
    let (mut t, mut rate, mut euler) = (Vec::new(), Vec::new(), Vec::new());
    let (mut stroke, mut stroke_sum, mut stroke_n) = (0i64, BodyFrd::zeros(), 0.0);
    let mut held = BodyFrd::zeros();
    for k in 0..400 {
        let s = plant.state();
        let (phi, theta, psi) = s.attitude.euler_angles();
        let w = s.body_rates_rad_s;
        t.push(k as f64 * 1e-3);
        rate.push((w.y * phi.sin() + w.z * phi.cos()) / theta.cos());
        euler.push([phi, theta, psi]);
        let now = (k as f64 * 1e-3 * 150.0).floor() as i64;
        if now != stroke {
            held = stroke_sum / stroke_n;
            (stroke, stroke_sum, stroke_n) = (now, BodyFrd::zeros(), 0.0);
        }
        stroke_sum += w;
        stroke_n += 1.0;
        let fb = match feedback {
            Feedback::True => w,
            Feedback::StrokeMean => held,
        };
        let out = c.step(k as f64 * 1e-3, &s.attitude, Some(&fb), &dir, 0.0);
        let wrench = Wrench::new(BodyFrd::zeros(), out.wrench.torque_body_n_m);
        for _ in 0..4 {
            plant.step(&wrench, 2.5e-4).unwrap();
        }
    }
    (t, rate, euler)
}

/// A 12° turn is one saccade of Table 5-1's 20–30 ms that turns the
/// commanded amount, within Schilstra's 2000 °/s, with the roll towards the
/// turn centre and the nose up (Fig. 5-13).
#[test]
fn a_motor_program_saccade_lasts_20_to_30_ms_and_turns_the_commanded_amount() {
    let (t, rate, euler) = turn(12.0, true_rates());
    let list = SaccadeDetector::default().detect_series(&t, &rate);
    assert_eq!(list.len(), 1, "{list:?}");
    let s = list[0];
    let ms = 1e3 * s.duration_s;
    assert!((20.0..=30.0).contains(&ms), "duration {ms} ms");
    let turned = s.heading_change_rad.to_degrees();
    assert!((turned - 12.0).abs() < 1.5, "turned {turned}°");
    assert!(s.peak_yaw_rate_rad_s <= 2000f64.to_radians(), "{s:?}");
    // Final heading: held where the saccade ended, within the trigger.
    let last = euler.last().unwrap()[2].to_degrees();
    assert!((last - 12.0).abs() < 1.5, "final heading {last}°");
    // A right turn: roll right (+φ, FRD) and pitch up during the turn.
    let during: Vec<&[f64; 3]> = t
        .iter()
        .zip(&euler)
        .filter(|(x, _)| **x >= s.start_s && **x <= s.start_s + s.duration_s)
        .map(|(_, e)| e)
        .collect();
    assert!(during.len() >= 15);
    let roll_max = during.iter().map(|e| e[0]).fold(f64::MIN, f64::max);
    let pitch_mean = during.iter().map(|e| e[1]).sum::<f64>() / during.len() as f64;
    assert!(roll_max.to_degrees() > 2.0, "roll {roll_max}");
    assert!(pitch_mean > 0.0, "pitch {pitch_mean}");
    // The saccade's own overshoot does not fire a second one.
    assert!(
        rate.iter().filter(|r| **r < -150f64.to_radians()).count() == 0,
        "a counter-turn above 150 °/s"
    );
}

/// Fed the stroke-mean rate of a haltere decoder (a stroke old, held), the
/// default program, whose internal model has that delay, still makes one
/// 20–30 ms saccade of the commanded 12° without a counter-turn; a model
/// without the delay brakes too long on the stale rate and swings back
/// further.
#[test]
fn the_feedback_delay_of_the_model_matches_a_stroke_mean_decoder() {
    let back = |p: MotorProgramParams| {
        let (t, rate, _) = turn_with(12.0, p, Feedback::StrokeMean);
        let list = SaccadeDetector::default().detect_series(&t, &rate);
        let worst = rate.iter().copied().fold(0.0f64, f64::min).to_degrees();
        (list, worst)
    };
    let (list, worst_delayed) = back(MotorProgramParams::default());
    assert_eq!(list.len(), 1, "{list:?}");
    let ms = 1e3 * list[0].duration_s;
    assert!((20.0..=30.0).contains(&ms), "duration {ms} ms");
    let turned = list[0].heading_change_rad.to_degrees();
    assert!((turned - 12.0).abs() < 1.5, "turned {turned}°");
    assert!(worst_delayed > -150.0, "counter-turn {worst_delayed} °/s");
    let (_, worst_undelayed) = back(true_rates());
    assert!(
        worst_undelayed < worst_delayed,
        "{worst_undelayed} vs {worst_delayed} °/s"
    );
}

/// Bender and Dickinson: more haltere feedback during the program, smaller
/// saccades; less feedback, larger ones (the timing assumes the nominal gain).
#[test]
fn more_haltere_feedback_makes_the_saccade_smaller() {
    let amplitude = |g: f64| {
        let p = MotorProgramParams {
            feedback_gain: g,
            // One saccade only: the follow-up correction is not measured.
            refractory_s: 1.0,
            ..true_rates()
        };
        let (t, rate, _) = turn(30.0, p);
        let list = SaccadeDetector::default().detect_series(&t, &rate);
        assert!(!list.is_empty(), "gain {g}");
        list[0].heading_change_rad.to_degrees()
    };
    let (a_half, a_one, a_two) = (amplitude(0.5), amplitude(1.0), amplitude(2.0));
    assert!(a_half > a_one && a_one > a_two, "{a_half} {a_one} {a_two}");
    assert!((a_one - 30.0).abs() < 3.0, "{a_one}");
}

/// An error beyond the largest amplitude is turned by a series of saccades,
/// each below 50° (Table 5-1).
#[test]
fn a_large_turn_is_a_series_of_saccades_below_50_degrees() {
    let (t, rate, euler) = turn(120.0, true_rates());
    let list = SaccadeDetector::default().detect_series(&t, &rate);
    assert!(list.len() >= 3, "{list:?}");
    for s in &list {
        assert!(s.heading_change_rad.abs().to_degrees() < 50.0, "{s:?}");
    }
    // Turns into the command; what goes back is a few degrees of correction.
    let into: Vec<f64> = list
        .iter()
        .map(|s| s.heading_change_rad.to_degrees())
        .filter(|a| *a > 0.0)
        .collect();
    assert!(
        into.len() >= 3 && into.iter().sum::<f64>() > 100.0,
        "{list:?}"
    );
    for s in list.iter().filter(|s| s.heading_change_rad < 0.0) {
        assert!(s.heading_change_rad.to_degrees() > -6.0, "{s:?}");
    }
    let last = euler.last().unwrap()[2].to_degrees();
    let trigger = MotorProgramParams::default().trigger_deg;
    assert!((last - 120.0).abs() <= trigger, "final heading {last}°");
}

#[test]
#[ignore]
fn print_turn() {
    let deg: f64 = std::env::var("TURN").map_or(25.0, |v| v.parse().unwrap());
    let (t, rate, euler) = turn(deg, true_rates());
    for k in (0..150).step_by(2) {
        println!(
            "{:.3} rate {:7.2} yaw {:6.1} pitch {:5.1} roll {:5.1}",
            t[k],
            rate[k],
            euler[k][2].to_degrees(),
            euler[k][1].to_degrees(),
            euler[k][0].to_degrees()
        );
    }
    println!("{:?}", SaccadeDetector::default().detect_series(&t, &rate));
}

/// Arena 1's first 3.6 s: with the first-guess behaviour gains the fly
/// dithers (a 1 s window with four or more yaw reversals, 40° hysteresis);
/// with the fitted defaults it does not. Truth feedback: the dithering is
/// the behaviour loop's, not the gyro's.
#[test]
fn the_fitted_gains_do_not_dither_where_the_first_guess_does() {
    use behaviour::{BehaviourParams, GeneratorParams, Scenario};
    use flight_sim::{fly, FeedbackMode, SimConfig};
    let mut sc = Scenario::random(1, &GeneratorParams::default());
    sc.duration_s = 3.6;
    let max_reversals = |behaviour: BehaviourParams| {
        let cfg = SimConfig {
            behaviour,
            feedback: FeedbackMode::Truth,
            monitor_halteres: false,
            ..SimConfig::default()
        };
        let f = fly(&sc, &cfg).unwrap();
        assert!(f.end_time_s > 3.0, "{:?}", f.outcome);
        f.summary().dithering.max_reversals_in_window
    };
    let guess = max_reversals(BehaviourParams::first_guess());
    let fitted = max_reversals(BehaviourParams::default());
    assert!(guess >= 4, "first guess: {guess} reversals in 1 s");
    assert!(fitted < 4, "fitted: {fitted} reversals in 1 s");
}
