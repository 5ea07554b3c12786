//! The chambers' valves and pressures: binary inflation/deflation valves driven by pulse-width
//! modulation at the control rate, with a switching dead time, and first-order pressure flow.

use crate::params::HandParams;

/// Number of air chambers of the RBO Hand 2: four fingers and three thumb actuators.
pub const CHAMBERS: usize = 7;

/// Chamber names in action and pressure order.
pub const CHAMBER_NAMES: [&str; CHAMBERS] = [
    "index",
    "middle",
    "ring",
    "little",
    "thumb_abduction",
    "thumb_base",
    "thumb_distal",
];

/// What a chamber's valves do at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValveState {
    /// The inflation valve to the supply is open.
    Inflating,
    /// The deflation valve to atmosphere is open.
    Deflating,
    /// Both valves closed: the chamber holds its air, apart from a small leak.
    Closed,
}

/// The signed PWM duty fraction of an action component: d = 2 sigmoid(u) - 1 = tanh(u / 2),
/// in (-1, 1). d > 0 opens the inflation valve for d of the control period, d < 0 the
/// deflation valve for |d| of it.
pub fn duty_fraction(action: f64) -> f64 {
    (0.5 * action).tanh()
}

/// The seven chambers' absolute pressures and the valve commands of the current and the
/// previous control step (a command switches the valve after the dead time, so the previous
/// step's opening can spill into the current one).
#[derive(Debug, Clone, PartialEq)]
pub struct Pneumatics {
    pressures_kpa: [f64; CHAMBERS],
    duty: [f64; CHAMBERS],
    previous_duty: [f64; CHAMBERS],
    atmosphere_kpa: f64,
    supply_kpa: f64,
    inflation_tau: f64,
    deflation_tau: f64,
    leak_tau: f64,
    dead_time: f64,
    period: f64,
}

impl Pneumatics {
    /// All chambers at atmospheric pressure, valves closed.
    pub fn new(params: &HandParams) -> Pneumatics {
        Pneumatics {
            pressures_kpa: [params.atmosphere_kpa; CHAMBERS],
            duty: [0.0; CHAMBERS],
            previous_duty: [0.0; CHAMBERS],
            atmosphere_kpa: params.atmosphere_kpa,
            supply_kpa: params.supply_kpa,
            inflation_tau: params.inflation_time_constant_s,
            deflation_tau: params.deflation_time_constant_s,
            leak_tau: params.leak_time_constant_s,
            dead_time: params.valve_dead_time_s,
            period: params.control_period_s(),
        }
    }

    /// Starts a control step with the action u (one component per chamber, finite).
    pub fn command(&mut self, action: &[f64]) {
        self.previous_duty = self.duty;
        for (d, &u) in self.duty.iter_mut().zip(action) {
            *d = duty_fraction(u);
        }
    }

    /// The valve state of `chamber` at `time_in_step` seconds after the current command:
    /// open on [dead, dead + |d| T) of the current command, or until dead + |d_prev| T - T of
    /// the previous one.
    pub fn valve_state(&self, chamber: usize, time_in_step: f64) -> ValveState {
        let open = |d: f64, start: f64| {
            let end = start + d.abs() * self.period;
            if time_in_step >= start && time_in_step < end {
                if d > 0.0 {
                    Some(ValveState::Inflating)
                } else {
                    Some(ValveState::Deflating)
                }
            } else {
                None
            }
        };
        open(self.duty[chamber], self.dead_time)
            .or_else(|| open(self.previous_duty[chamber], self.dead_time - self.period))
            .unwrap_or(ValveState::Closed)
    }

    /// Advances every chamber by `dt` from `time_in_step` with the valve state at the middle
    /// of the interval: p <- p_target + (p - p_target) exp(-dt / tau), the exact solution of
    /// first-order flow towards supply (inflating), atmosphere (deflating) or atmosphere with
    /// the leak's time constant (closed). It never leaves [atmosphere, supply].
    pub fn advance(&mut self, time_in_step: f64, dt: f64) {
        for c in 0..CHAMBERS {
            let (target, tau) = match self.valve_state(c, time_in_step + 0.5 * dt) {
                ValveState::Inflating => (self.supply_kpa, self.inflation_tau),
                ValveState::Deflating => (self.atmosphere_kpa, self.deflation_tau),
                ValveState::Closed => (self.atmosphere_kpa, self.leak_tau),
            };
            let p = target + (self.pressures_kpa[c] - target) * (-dt / tau).exp();
            self.pressures_kpa[c] = p.clamp(self.atmosphere_kpa, self.supply_kpa);
        }
    }

    /// Absolute chamber pressures (kPa).
    pub fn pressures_kpa(&self) -> &[f64; CHAMBERS] {
        &self.pressures_kpa
    }

    /// Gauge pressure of one chamber, p - p_atm (kPa).
    pub fn gauge_kpa(&self, chamber: usize) -> f64 {
        self.pressures_kpa[chamber] - self.atmosphere_kpa
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valve_opens_after_dead_time_for_duty_fraction() {
        let params = HandParams::default();
        let mut pn = Pneumatics::new(&params);
        pn.command(&[10.0, -10.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(pn.valve_state(0, 0.01), ValveState::Closed);
        assert_eq!(pn.valve_state(0, 0.03), ValveState::Inflating);
        assert_eq!(pn.valve_state(1, 0.1), ValveState::Deflating);
        assert_eq!(pn.valve_state(2, 0.1), ValveState::Closed);
        let d = duty_fraction(1.0);
        assert_eq!(
            pn.valve_state(3, 0.02 + 0.2 * d - 0.001),
            ValveState::Inflating
        );
        assert_eq!(
            pn.valve_state(3, 0.02 + 0.2 * d + 0.001),
            ValveState::Closed
        );
        // A nearly full previous opening spills past the next step's start.
        pn.command(&[0.0; CHAMBERS]);
        assert_eq!(pn.valve_state(0, 0.01), ValveState::Inflating);
        assert_eq!(pn.valve_state(0, 0.05), ValveState::Closed);
    }

    #[test]
    fn pressure_rises_towards_supply_and_holds() {
        let params = HandParams::default();
        let mut pn = Pneumatics::new(&params);
        pn.command(&[10.0; CHAMBERS]);
        for i in 0..100 {
            pn.advance(i as f64 * 0.002, 0.002);
        }
        let after_fill = pn.pressures_kpa()[0];
        assert!(after_fill > params.atmosphere_kpa + 50.0, "{after_fill}");
        assert!(after_fill <= params.supply_kpa);
        pn.command(&[0.0; CHAMBERS]);
        for i in 0..100 {
            pn.advance(i as f64 * 0.002, 0.002);
        }
        let held = pn.pressures_kpa()[0];
        // Holding: only the previous step's spill-over (< 0.02 s) and the slow leak.
        assert!((held - after_fill).abs() < 20.0, "{held} vs {after_fill}");
    }
}
