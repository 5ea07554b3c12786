//! The physical parameters of the simulated RBO Hand 2, its pneumatics and its sensors, with
//! the source or reasoning for every value.

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Every tunable number of the hand model. `HandParams::default()` is the documented model;
/// `validate()` refuses values without physical meaning.
///
/// Sources: SoMo's pseudo-rigid-body finger (Graule, Teeple, Wood: 0.1 m, tip stiffness about
/// 6.1 N/m along the bending axis, 0.75 N blocked force at 100 kPa); PneuFlex actuators of the
/// RBO Hand 2 (Deimel and Brock, IJRR 2016: run at about 50 to 400 kPa, silicone Elastosil
/// M4601, density 1130 kg/m^3); pneumatic time constants from tens of milliseconds for small
/// cylinders (Kumar, Todorov, Levine 2016) to longer for finger chambers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandParams {
    /// Rigid links per finger (pseudo-rigid-body segments). 5: SoMo uses 4 to 6; 5 keeps the
    /// bend smooth at the cost of one joint per link.
    pub finger_links: usize,
    /// Finger length (m). 0.12: the RBO Hand 2's PneuFlex fingers are 0.1 to 0.13 m long; the
    /// upper end is chosen so that a fingertip sweeps far enough to push a bead 8 cm.
    pub finger_length_m: f64,
    /// Finger link radius (m), capsule colliders. 0.009: the PneuFlex cross-section is about
    /// 18 mm wide.
    pub finger_radius_m: f64,
    /// Distance between neighbouring finger bases along the palm (m). 0.03: the RBO Hand 2's
    /// finger pitch on its palm scaffold.
    pub finger_spacing_m: f64,
    /// Lengths of the thumb's links (m), base to tip: the abduction link, the base flexion
    /// link, the distal flexion links. The thumb is shorter than the fingers as on the real hand.
    pub thumb_link_lengths_m: Vec<f64>,
    /// Thumb base position relative to the mount (m): beside the index finger, across the palm
    /// (y) from the fingers and 2 cm higher, so that it opposes them in a grasp.
    pub thumb_base_m: [f64; 3],
    /// Link material density (kg/m^3). 1130: Elastosil M4601 silicone.
    pub link_density_kg_m3: f64,
    /// Finger tip stiffness along the bending direction (N/m). 6.1: SoMo's measured value.
    /// The joint stiffness follows from it by the pseudo-rigid-body relation
    /// k = L^2 K_b / (3/(2N) - 1/(2N^2)).
    pub tip_stiffness_n_per_m: f64,
    /// Blocked tip force at 100 kPa gauge (N). 0.75: SoMo's value; the bending moment at every
    /// joint is M = F_blocked L (p_gauge / 100 kPa).
    pub blocked_force_n_at_100kpa: f64,
    /// Stiffness multiplier of the thumb's abduction joint relative to a flexion joint. 2: the
    /// abduction actuator of the RBO Hand 2 is a short, stiff bellows.
    pub thumb_abduction_stiffness_scale: f64,
    /// Viscous damping of every hand joint (N m s/rad). 0.004: with k ~ 0.3 N m/rad this is a
    /// 13 ms joint time constant, silicone being heavily damped; rapier's default (0.1) would
    /// make 5 g links respond in about 1 s (docs/design.md 5.1).
    pub joint_damping_nms_per_rad: f64,
    /// Armature (reflected inertia, kg m^2) added to every hand joint. 1e-5, a tenth of a
    /// finger's inertia about its base: the silicone's own distributed mass, which the rigid
    /// links omit, and what keeps the 2 to 5 g links stable at a 4 ms step in squeezing contacts.
    pub joint_armature_kg_m2: f64,
    /// Joint angle limits (rad) of every flexion joint: slight hyper-extension when pressed
    /// back, and at most 0.7 rad per joint (a fully curled finger of 5 links bends 200 deg).
    pub joint_limits_rad: [f64; 2],
    /// Friction coefficient of the hand's silicone skin against the objects. 0.9: silicone
    /// rubber on plastic is about 0.8 to 1.2.
    pub skin_friction: f64,
    /// Atmospheric pressure (kPa, absolute). 101.325: standard atmosphere.
    pub atmosphere_kpa: f64,
    /// Supply pressure (kPa, absolute). 301.325, i.e. 200 kPa gauge: within PneuFlex's 50 to
    /// 400 kPa operating range.
    pub supply_kpa: f64,
    /// Time constant of a chamber filling through an open inflation valve (s). 0.15: finger
    /// chambers are larger than the tens-of-ms cylinders of Kumar et al.
    pub inflation_time_constant_s: f64,
    /// Time constant of a chamber emptying through an open deflation valve (s). 0.10.
    pub deflation_time_constant_s: f64,
    /// Time constant of the small leak to atmosphere when both valves are closed (s). 30.
    pub leak_time_constant_s: f64,
    /// Delay between a valve command and the valve switching (s). 0.02: fast solenoid valves.
    pub valve_dead_time_s: f64,
    /// Control rate (Hz). 5: the paper's rate; one action per 0.2 s PWM period.
    pub control_rate_hz: f64,
    /// Standard deviation of the pressure sensors' noise (kPa). 0.5: a 0.25 % full-scale sensor.
    pub pressure_noise_kpa: f64,
    /// Standard deviation of the motion-capture noise of each marker coordinate (m). 0.0005:
    /// typical of optical motion capture at this range.
    pub mocap_noise_m: f64,
    /// Standard deviation of the per-rollout perturbation of the hand's placement (m), drawn
    /// from the rollout's seed: the arm does not place the hand exactly twice. 0.002.
    pub placement_jitter_m: f64,
    /// Physics step (s). 0.004: 50 steps per control step; stable with 5 g links thanks to
    /// the implicit joint springs, and twice as fast as 0.002 s.
    pub physics_dt_s: f64,
    /// Solver iterations per physics step. 1: rapier's iterations are substeps, each
    /// rebuilding every finger chain's mass matrix and its LU, so one is about 1.6x the
    /// simulator speed of 2; the hand's physical properties hold unchanged and the trained
    /// policies' outcomes keep their distribution over seeds (docs/design.md 5.1,
    /// docs/experiments.md "Physics: one solver iteration per step, adopted").
    pub solver_iterations: usize,
}

impl Default for HandParams {
    fn default() -> Self {
        HandParams {
            finger_links: 5,
            finger_length_m: 0.12,
            finger_radius_m: 0.009,
            finger_spacing_m: 0.03,
            thumb_link_lengths_m: vec![0.012, 0.022, 0.024, 0.024],
            thumb_base_m: [-0.04, 0.095, 0.02],
            link_density_kg_m3: 1130.0,
            tip_stiffness_n_per_m: 6.1,
            blocked_force_n_at_100kpa: 0.75,
            thumb_abduction_stiffness_scale: 2.0,
            joint_damping_nms_per_rad: 0.004,
            joint_armature_kg_m2: 1e-5,
            joint_limits_rad: [-0.05, 0.7],
            skin_friction: 0.9,
            atmosphere_kpa: 101.325,
            supply_kpa: 301.325,
            inflation_time_constant_s: 0.15,
            deflation_time_constant_s: 0.10,
            leak_time_constant_s: 30.0,
            valve_dead_time_s: 0.02,
            control_rate_hz: 5.0,
            pressure_noise_kpa: 0.5,
            mocap_noise_m: 0.0005,
            placement_jitter_m: 0.002,
            physics_dt_s: 0.004,
            solver_iterations: 1,
        }
    }
}

fn invalid(field: &str, value: f64, expected: &str) -> SimError {
    SimError::InvalidParameter {
        field: field.to_string(),
        value,
        expected: expected.to_string(),
    }
}

fn positive(field: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "expected a finite number > 0"))
    }
}

fn non_negative(field: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "expected a finite number >= 0"))
    }
}

impl HandParams {
    /// Checks that every value has physical meaning; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        self.validate_geometry()?;
        self.validate_mechanics()?;
        self.validate_pneumatics()?;
        self.validate_timing()
    }

    /// The geometry: the finger links, lengths, radius and spacing (fingers must not
    /// overlap), the thumb's links and base, and the link density.
    fn validate_geometry(&self) -> Result<(), SimError> {
        if !(2..=10).contains(&self.finger_links) {
            return Err(invalid(
                "finger_links",
                self.finger_links as f64,
                "expected 2 to 10 links",
            ));
        }
        positive("finger_length_m", self.finger_length_m)?;
        positive("finger_radius_m", self.finger_radius_m)?;
        positive("finger_spacing_m", self.finger_spacing_m)?;
        if self.finger_spacing_m < 2.0 * self.finger_radius_m {
            return Err(invalid(
                "finger_spacing_m",
                self.finger_spacing_m,
                "expected at least twice finger_radius_m (fingers would overlap)",
            ));
        }
        if self.thumb_link_lengths_m.len() < 3 {
            return Err(invalid(
                "thumb_link_lengths_m",
                self.thumb_link_lengths_m.len() as f64,
                "expected at least 3 links (abduction, base flexion, distal flexion)",
            ));
        }
        for &l in &self.thumb_link_lengths_m {
            positive("thumb_link_lengths_m", l)?;
        }
        for &c in &self.thumb_base_m {
            if !c.is_finite() {
                return Err(invalid("thumb_base_m", c, "expected finite coordinates"));
            }
        }
        positive("link_density_kg_m3", self.link_density_kg_m3)?;
        Ok(())
    }

    /// The mechanics: tip stiffness, blocked force, the thumb's abduction stiffness scale,
    /// joint damping, armature and limits (lower <= 0 < upper), and skin friction.
    fn validate_mechanics(&self) -> Result<(), SimError> {
        positive("tip_stiffness_n_per_m", self.tip_stiffness_n_per_m)?;
        non_negative("blocked_force_n_at_100kpa", self.blocked_force_n_at_100kpa)?;
        positive(
            "thumb_abduction_stiffness_scale",
            self.thumb_abduction_stiffness_scale,
        )?;
        non_negative("joint_damping_nms_per_rad", self.joint_damping_nms_per_rad)?;
        non_negative("joint_armature_kg_m2", self.joint_armature_kg_m2)?;
        let [lo, hi] = self.joint_limits_rad;
        if !(lo.is_finite() && hi.is_finite() && lo <= 0.0 && hi > 0.0) {
            return Err(invalid(
                "joint_limits_rad",
                hi,
                "expected finite limits with lower <= 0 < upper",
            ));
        }
        non_negative("skin_friction", self.skin_friction)?;
        Ok(())
    }

    /// The pneumatics: atmosphere, a supply above it, and the inflation, deflation and leak
    /// time constants.
    fn validate_pneumatics(&self) -> Result<(), SimError> {
        positive("atmosphere_kpa", self.atmosphere_kpa)?;
        if !(self.supply_kpa.is_finite() && self.supply_kpa > self.atmosphere_kpa) {
            return Err(invalid(
                "supply_kpa",
                self.supply_kpa,
                &format!(
                    "expected a supply above atmosphere_kpa = {}",
                    self.atmosphere_kpa
                ),
            ));
        }
        positive("inflation_time_constant_s", self.inflation_time_constant_s)?;
        positive("deflation_time_constant_s", self.deflation_time_constant_s)?;
        positive("leak_time_constant_s", self.leak_time_constant_s)?;
        Ok(())
    }

    /// The timing and noise: the control rate, a valve dead time under one control period, the
    /// sensor noise and placement jitter, a physics step dividing the control period, and at
    /// least one solver iteration.
    fn validate_timing(&self) -> Result<(), SimError> {
        positive("control_rate_hz", self.control_rate_hz)?;
        non_negative("valve_dead_time_s", self.valve_dead_time_s)?;
        if self.valve_dead_time_s >= self.control_period_s() {
            return Err(invalid(
                "valve_dead_time_s",
                self.valve_dead_time_s,
                "expected less than one control period",
            ));
        }
        non_negative("pressure_noise_kpa", self.pressure_noise_kpa)?;
        non_negative("mocap_noise_m", self.mocap_noise_m)?;
        non_negative("placement_jitter_m", self.placement_jitter_m)?;
        positive("physics_dt_s", self.physics_dt_s)?;
        let steps = self.control_period_s() / self.physics_dt_s;
        if (steps - steps.round()).abs() > 1e-6 || steps.round() < 1.0 {
            return Err(invalid(
                "physics_dt_s",
                self.physics_dt_s,
                "expected a whole number of physics steps per control period",
            ));
        }
        if self.solver_iterations == 0 {
            return Err(invalid("solver_iterations", 0.0, "expected at least 1"));
        }
        Ok(())
    }

    /// The control period 1 / rate (s).
    pub fn control_period_s(&self) -> f64 {
        1.0 / self.control_rate_hz
    }

    /// Physics steps per control step.
    pub fn physics_steps_per_control(&self) -> usize {
        (self.control_period_s() / self.physics_dt_s).round() as usize
    }

    /// Flexion joint stiffness (N m/rad) of a chain of `links` links over `length`:
    /// k = L^2 K_b / (3/(2N) - 1/(2N^2)) (SoMo's pseudo-rigid-body relation).
    pub fn joint_stiffness(&self, length: f64, links: usize) -> f64 {
        let n = links as f64;
        length * length * self.tip_stiffness_n_per_m / (3.0 / (2.0 * n) - 1.0 / (2.0 * n * n))
    }

    /// Bending moment per kPa of gauge pressure at every joint of an actuator of `length`
    /// (N m/kPa): F_blocked L / 100 kPa.
    pub fn moment_per_kpa(&self, length: f64) -> f64 {
        self.blocked_force_n_at_100kpa * length / 100.0
    }
}
