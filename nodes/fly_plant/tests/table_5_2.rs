//! Table 5-2 computed from Table 5-1 as §5.2.3 says, the species preset, and
//! the JSON form of the derived values.

use std::f64::consts::PI;

use fly_plant::{
    derive_table_5_2, AttitudeLoopDesign, DerivedParams, FlyPlant, Integrator, PerAxis,
    PlantParams, RigidBodyState, Species, Wrench,
};
use nalgebra::Vector3;

/// Table 5-1 typed in from the text, in the dissertation's units, converted
/// here with π/180 and g = 9.80665 m/s² (independently of the crate's constructor).
fn table_5_1() -> Species {
    let g = 9.80665;
    let deg = PI / 180.0;
    Species {
        name: "Calliphora vicina".into(),
        mass_kg: 100.0 * 1e-6,
        inertia: fly_plant::Inertia::diagonal(3.4e-10, 7.5e-10, 8.8e-10),
        max_angular_velocity_rad_s: 2000.0 * deg,
        max_angular_acceleration_rad_s2: 1.2e5 * deg,
        max_horizontal_speed_m_s: 2.0,
        max_vertical_speed_m_s: 0.8,
        max_horizontal_acceleration_m_s2: 2.0 * g,
        max_vertical_acceleration_m_s2: g,
        saccade: None,
        flapping: None,
        source: None,
    }
}

fn preset_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../launch_configs/species/calliphora_vicina.yaml")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn derived_values_equal_the_section_5_2_3_formulas() {
    let s = table_5_1();
    let d = derive_table_5_2(&s, &AttitudeLoopDesign::default()).unwrap();
    let wn = 2.0 * PI * 5.0;
    let zeta = 0.5;
    let j = [3.4e-10, 7.5e-10, 8.8e-10];
    let axes = |p: &PerAxis| [p.roll, p.pitch, p.yaw];
    for (k, &jk) in j.iter().enumerate() {
        let tmax = jk * s.max_angular_acceleration_rad_s2;
        assert!(rel(axes(&d.max_torque_n_m)[k], tmax) < 1e-15);
        assert!(rel(axes(&d.prop_gain_n_m_per_rad)[k], wn * wn * jk) < 1e-15);
        assert!(rel(axes(&d.rate_gain_n_m_per_rad_s)[k], 2.0 * zeta * wn * jk) < 1e-15);
        let w = s.max_angular_velocity_rad_s;
        // Rotational drag takes half the maximum torque at ω_max.
        assert!(
            rel(
                axes(&d.rot_drag_coeff_n_m_per_rad2_s2)[k] * w * w,
                0.5 * tmax
            ) < 1e-15
        );
        assert!(rel(axes(&d.natural_frequency_rad_s)[k], wn) < 1e-15);
        assert_eq!(axes(&d.natural_frequency_hz)[k], 5.0);
        assert_eq!(axes(&d.damping_ratio)[k], 0.5);
    }
    let fmax = s.mass_kg * s.max_horizontal_acceleration_m_s2;
    assert!(rel(d.max_force_n, fmax) < 1e-15);
    // Drag balances the maximum force at the maximum speed.
    assert!(rel(d.drag_coeff_n_per_m2_s2 * 2.0 * 2.0, fmax) < 1e-15);
    assert!(rel(d.max_vertical_force_n, s.mass_kg * 9.80665) < 1e-15);
}

/// `(computed, printed, half a unit in the printed last digit)`.
fn against_print(d: &DerivedParams) -> Vec<(&'static str, f64, f64, f64)> {
    vec![
        ("Max Force", d.max_force_n, 0.002, 0.0005),
        ("Drag Coeff", d.drag_coeff_n_per_m2_s2, 0.0005, 0.00005),
        ("Max Torque Roll", d.max_torque_n_m.roll, 7.12e-7, 0.005e-7),
        (
            "Max Torque Pitch",
            d.max_torque_n_m.pitch,
            1.57e-6,
            0.005e-6,
        ),
        ("Max Torque Yaw", d.max_torque_n_m.yaw, 1.84e-6, 0.005e-6),
        ("Natural Freq. Roll", d.natural_frequency_hz.roll, 5.0, 0.5),
        (
            "Natural Freq. Pitch",
            d.natural_frequency_hz.pitch,
            5.0,
            0.5,
        ),
        ("Natural Freq. Yaw", d.natural_frequency_hz.yaw, 5.0, 0.5),
        ("Damping Coef Roll", d.damping_ratio.roll, 0.5, 0.05),
        ("Damping Coef Pitch", d.damping_ratio.pitch, 0.5, 0.05),
        ("Damping Coef Yaw", d.damping_ratio.yaw, 0.5, 0.05),
        (
            "Prop Gain Roll",
            d.prop_gain_n_m_per_rad.roll,
            3.36e-7,
            0.005e-7,
        ),
        (
            "Prop Gain Pitch",
            d.prop_gain_n_m_per_rad.pitch,
            7.40e-7,
            0.005e-7,
        ),
        (
            "Prop Gain Yaw",
            d.prop_gain_n_m_per_rad.yaw,
            8.69e-7,
            0.005e-7,
        ),
        (
            "Rate Gain Roll",
            d.rate_gain_n_m_per_rad_s.roll,
            1.07e-8,
            0.005e-8,
        ),
        (
            "Rate Gain Pitch",
            d.rate_gain_n_m_per_rad_s.pitch,
            2.36e-8,
            0.005e-8,
        ),
        (
            "Rate Gain Yaw",
            d.rate_gain_n_m_per_rad_s.yaw,
            2.76e-8,
            0.005e-8,
        ),
        (
            "Drag Coeff Roll",
            d.rot_drag_coeff_n_m_per_rad2_s2.roll,
            2.92e-10,
            0.005e-10,
        ),
        (
            "Drag Coeff Pitch",
            d.rot_drag_coeff_n_m_per_rad2_s2.pitch,
            6.45e-10,
            0.005e-10,
        ),
        (
            "Drag Coeff Yaw",
            d.rot_drag_coeff_n_m_per_rad2_s2.yaw,
            7.56e-10,
            0.005e-10,
        ),
    ]
}

/// Table 5-2 as printed in the dissertation. Each printed number is matched
/// to within half a unit of its last printed digit, i.e. the computed value
/// must round to the printed one (the text gives 1 significant figure for the
/// force and drag, 3 for torques and gains). A tiny slack (1e-6 of the value)
/// allows for binary rounding at an exact half.
#[test]
fn derived_values_round_to_the_printed_table_5_2() {
    let d = derive_table_5_2(&table_5_1(), &AttitudeLoopDesign::default()).unwrap();
    for (name, computed, printed, half_ulp) in against_print(&d) {
        eprintln!("{name:>20}: computed {computed:.6e}  printed {printed:e}");
        assert!(
            (computed - printed).abs() <= half_ulp + 1e-6 * printed.abs(),
            "{name}: computed {computed:e} does not round to printed {printed:e}"
        );
    }
}

#[test]
fn rate_gain_share_of_max_torque_at_max_rate_is_pi_over_6() {
    // §5.2.3: control and aerodynamic damping were to share the maximum torque
    // equally at ω_max. With ζ = 0.5, ω_n = 2π·5 rad/s and Table 5-1,
    // K_d ω_max / T_max = 2ζ ω_n ω_max / α_max = 2π·5·2000/1.2e5 = π/6 ≈ 0.524:
    // "equally" holds to 5 %, the drag share is exactly 0.5.
    let s = table_5_1();
    let d = derive_table_5_2(&s, &AttitudeLoopDesign::default()).unwrap();
    let share =
        d.rate_gain_n_m_per_rad_s.roll * s.max_angular_velocity_rad_s / d.max_torque_n_m.roll;
    assert!(rel(share, PI / 6.0) < 1e-14, "{share}");
}

#[test]
fn preset_file_holds_table_5_1() {
    let from_file = Species::from_yaml_file(preset_path()).unwrap();
    let t = table_5_1();
    assert_eq!(from_file.name, t.name);
    for (name, a, b) in [
        ("mass", from_file.mass_kg, t.mass_kg),
        ("ixx", from_file.inertia.ixx, t.inertia.ixx),
        ("iyy", from_file.inertia.iyy, t.inertia.iyy),
        ("izz", from_file.inertia.izz, t.inertia.izz),
        (
            "w_max",
            from_file.max_angular_velocity_rad_s,
            t.max_angular_velocity_rad_s,
        ),
        (
            "a_max",
            from_file.max_angular_acceleration_rad_s2,
            t.max_angular_acceleration_rad_s2,
        ),
        (
            "v_h",
            from_file.max_horizontal_speed_m_s,
            t.max_horizontal_speed_m_s,
        ),
        (
            "v_v",
            from_file.max_vertical_speed_m_s,
            t.max_vertical_speed_m_s,
        ),
        (
            "a_h",
            from_file.max_horizontal_acceleration_m_s2,
            t.max_horizontal_acceleration_m_s2,
        ),
        (
            "a_v",
            from_file.max_vertical_acceleration_m_s2,
            t.max_vertical_acceleration_m_s2,
        ),
    ] {
        assert!(rel(a, b) < 1e-15, "{name}: file {a:e} vs Table 5-1 {b:e}");
    }
    assert_eq!(from_file.inertia.ixy, 0.0);
    let sac = from_file.saccade.unwrap();
    assert!(rel(sac.max_angle_rad, 50f64.to_radians()) < 1e-15);
    // The built-in constructor agrees with the file.
    let builtin = Species::calliphora_vicina();
    assert!(
        rel(
            builtin.max_angular_velocity_rad_s,
            from_file.max_angular_velocity_rad_s
        ) < 1e-15
    );
    assert!(rel(builtin.mass_kg, from_file.mass_kg) < 1e-15);
}

#[test]
fn bad_yaml_is_refused_naming_the_field() {
    let text = std::fs::read_to_string(preset_path()).unwrap();
    let neg = text.replace("ixx: 3.4e-10", "ixx: -3.4e-10");
    let e = Species::from_yaml_str(&neg).unwrap_err();
    assert!(e.to_string().contains("inertia.ixx"), "{e}");
    let nan = text.replace("mass_kg: 1.0e-4", "mass_kg: .nan");
    let e = Species::from_yaml_str(&nan).unwrap_err();
    assert!(
        e.to_string().contains("mass_kg") && e.to_string().contains("must be finite"),
        "{e}"
    );
    let typo = text.replace("max_vertical_speed_m_s", "max_vertical_sped_m_s");
    let e = Species::from_yaml_str(&typo).unwrap_err();
    assert!(e.to_string().contains("max_vertical_sped_m_s"), "{e}");
    let e = Species::from_yaml_file("no/such/species.yaml").unwrap_err();
    assert!(e.to_string().contains("no/such/species.yaml"), "{e}");
    let bad_design = AttitudeLoopDesign {
        damping_ratio: f64::NAN,
        ..Default::default()
    };
    let e = derive_table_5_2(&table_5_1(), &bad_design).unwrap_err();
    assert!(e.to_string().contains("damping_ratio"), "{e}");
}

#[test]
fn derived_json_is_si_and_round_trips() {
    let d = derive_table_5_2(&table_5_1(), &AttitudeLoopDesign::default()).unwrap();
    let json = serde_json::to_string_pretty(&d).unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["species"], "Calliphora vicina");
    let tmax = v["max_torque_n_m"]["pitch"].as_f64().unwrap();
    assert!(rel(tmax, 7.5e-10 * 1.2e5 * PI / 180.0) < 1e-15);
    let wn = v["natural_frequency_rad_s"]["yaw"].as_f64().unwrap();
    assert!(rel(wn, 10.0 * PI) < 1e-15);
    // serde_json's default parser may be off by one ulp, so compare to 1e-15.
    let back: DerivedParams = serde_json::from_str(&json).unwrap();
    assert_eq!(back.species, d.species);
    for (a, b) in against_print(&back).iter().zip(against_print(&d)) {
        assert!(rel(a.1, b.1) < 1e-15, "{}", a.0);
    }
    assert!(rel(back.max_vertical_force_n, d.max_vertical_force_n) < 1e-15);
}

#[test]
fn table_5_2_plant_reaches_design_limits() {
    // With the derived drag, the maximum force drives the fly to exactly the
    // maximum speed, and half the maximum torque (the drag share) spins it up
    // to exactly the maximum angular velocity (§5.2.3).
    let s = Species::from_yaml_file(preset_path()).unwrap();
    let d = s.derive(&AttitudeLoopDesign::default()).unwrap();
    let mut p = PlantParams::from_species(&s, &d);
    p.gravity_m_s2 = 0.0;
    p.integrator = Integrator::Abm4;
    // Separately: a spinning body would turn the body-fixed force in the world.
    let force = Wrench::new(Vector3::new(d.max_force_n, 0.0, 0.0), Vector3::zeros());
    let torque = Wrench::new(
        Vector3::zeros(),
        Vector3::new(0.0, 0.0, 0.5 * d.max_torque_n_m.yaw),
    );
    let mut fwd = FlyPlant::new(p.clone(), RigidBodyState::default()).unwrap();
    let mut spin = FlyPlant::new(p, RigidBodyState::default()).unwrap();
    for _ in 0..40_000 {
        fwd.step(&force, 5e-5).unwrap();
        spin.step(&torque, 5e-5).unwrap();
    }
    let v = fwd.state().velocity_ned_m_s();
    assert!(rel(v.x, s.max_horizontal_speed_m_s) < 1e-9, "{v:?}");
    let w = spin.state().body_rates_rad_s;
    assert!(rel(w.z, s.max_angular_velocity_rad_s) < 1e-9, "{w:?}");
}
