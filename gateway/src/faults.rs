//! Servo failure injection (MAV_CMD_INJECT_FAILURE, SPEC §4). The gateway plays
//! the autopilot, so it emulates the failure on its own outputs, as PX4 does:
//! an OFF servo is commanded to neutral and an allocator sees effectiveness 0;
//! a STUCK servo is held at its last position, the allocator sees effectiveness
//! 0 and the stuck surface's moment is subtracted from d_des.

use crate::mapping::N_SURFACES;
use nalgebra::{DMatrix, DVector};

/// FAILURE_UNIT_SYSTEM_SERVO.
pub const UNIT_SERVO: f32 = 102.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Servo {
    Ok,
    Off,
    /// Held at this angle (deg).
    Stuck(f64),
}

/// The answer to an injection command.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Accepted(String),
    /// Understood but refused (bad instance, not-a-number parameters).
    Denied(i32, String),
    /// A unit or failure type the gateway does not emulate.
    Unsupported(i32, String),
}

/// Reason codes in COMMAND_ACK.result_param2.
pub mod reason {
    pub const UNIT: i32 = 1;
    pub const TYPE: i32 = 2;
    pub const INSTANCE: i32 = 3;
}

#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    pub servo: [Servo; N_SURFACES],
}

impl Default for Faults {
    fn default() -> Self {
        Self { servo: [Servo::Ok; N_SURFACES] }
    }
}

fn integral(v: f32) -> Option<i64> {
    (v.is_finite() && v.fract() == 0.0 && v.abs() < 1e6).then_some(v as i64)
}

impl Faults {
    /// Apply MAV_CMD_INJECT_FAILURE(param1 unit, param2 type, param3 instance).
    /// `last_u` (deg) is where a newly stuck surface stays.
    pub fn inject(&mut self, unit: f32, kind: f32, instance: f32, last_u: &[f64]) -> Reply {
        if integral(unit) != Some(UNIT_SERVO as i64) {
            return Reply::Unsupported(reason::UNIT, format!("failure unit {unit} unsupported, only servo (102)"));
        }
        let kind = match integral(kind) {
            Some(0) => Servo::Ok,
            Some(1) => Servo::Off,
            Some(2) => Servo::Stuck(0.0),
            _ => {
                return Reply::Unsupported(
                    reason::TYPE,
                    format!("failure type {kind} unsupported (0 ok,1 off,2 stuck)"),
                );
            }
        };
        let targets: Vec<usize> = match integral(instance) {
            Some(0) => (0..N_SURFACES).collect(),
            Some(i) if (1..=N_SURFACES as i64).contains(&i) => vec![i as usize - 1],
            _ => return Reply::Denied(reason::INSTANCE, format!("servo instance {instance} invalid (1..7, 0 all)")),
        };
        for &i in &targets {
            self.servo[i] = match (kind, self.servo[i]) {
                // Already stuck: stays where it stuck.
                (Servo::Stuck(_), Servo::Stuck(at)) => Servo::Stuck(at),
                (Servo::Stuck(_), _) => Servo::Stuck(last_u.get(i).copied().filter(|v| v.is_finite()).unwrap_or(0.0)),
                (k, _) => k,
            };
        }
        let what = match kind {
            Servo::Ok => "ok",
            Servo::Off => "off",
            Servo::Stuck(_) => "stuck",
        };
        let which = if targets.len() == 1 { format!("servo {}", targets[0] + 1) } else { "all servos".to_string() };
        Reply::Accepted(format!("{which} {what}"))
    }

    /// The effectiveness the allocator sees (0 for an OFF or STUCK servo) and
    /// the moment of the stuck servos, B·diag(eff_est)·u_stuck, to subtract
    /// from d_des (None when no servo is stuck).
    pub fn allocation_inputs(&self, eff_est: &[f64], b: &DMatrix<f64>) -> (DVector<f64>, Option<DVector<f64>>) {
        let (mut eff, mut offset) = (DVector::zeros(N_SURFACES), DVector::zeros(3));
        let stuck = self.allocation_inputs_into(eff_est, b, &mut eff, &mut offset);
        (eff, stuck.then_some(offset))
    }

    /// As [`allocation_inputs`](Self::allocation_inputs), into `eff` (N_SURFACES)
    /// and `offset` (3) without a heap allocation (the gateway's per-state path,
    /// issue 12); true when a servo is stuck (the offset applies).
    pub fn allocation_inputs_into(
        &self,
        eff_est: &[f64],
        b: &DMatrix<f64>,
        eff: &mut DVector<f64>,
        offset: &mut DVector<f64>,
    ) -> bool {
        for (i, e) in eff.iter_mut().enumerate() {
            *e = eff_est.get(i).copied().unwrap_or(1.0);
        }
        offset.fill(0.0);
        let mut stuck = false;
        for (i, s) in self.servo.iter().enumerate().take(eff.len()) {
            match *s {
                Servo::Ok => {}
                Servo::Off => eff[i] = 0.0,
                Servo::Stuck(at) => {
                    if i < b.ncols() {
                        offset.axpy(eff[i] * at, &b.column(i), 1.0);
                        stuck = true;
                    }
                    eff[i] = 0.0;
                }
            }
        }
        stuck
    }

    /// Override the commanded angles with what the failed servos do.
    pub fn apply(&self, u: &mut [f64], neutral: &[f64]) {
        for (i, s) in self.servo.iter().enumerate().take(u.len()) {
            match *s {
                Servo::Ok => {}
                Servo::Off => u[i] = neutral.get(i).copied().unwrap_or(0.0),
                Servo::Stuck(at) => u[i] = at,
            }
        }
    }

    pub fn any(&self) -> bool {
        self.servo.iter().any(|s| *s != Servo::Ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_stuck_ok_per_instance_and_all() {
        let mut f = Faults::default();
        let u = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        assert!(matches!(f.inject(102.0, 1.0, 4.0, &u), Reply::Accepted(_)));
        assert_eq!(f.servo[3], Servo::Off);
        assert!(matches!(f.inject(102.0, 2.0, 7.0, &u), Reply::Accepted(_)));
        assert_eq!(f.servo[6], Servo::Stuck(7.0));
        // Stuck again later: keeps the first position.
        assert!(matches!(f.inject(102.0, 2.0, 7.0, &[0.0; 7]), Reply::Accepted(_)));
        assert_eq!(f.servo[6], Servo::Stuck(7.0));
        assert!(matches!(f.inject(102.0, 0.0, 0.0, &u), Reply::Accepted(_)));
        assert_eq!(f, Faults::default());
        assert!(matches!(f.inject(102.0, 1.0, 0.0, &u), Reply::Accepted(_)));
        assert!(f.servo.iter().all(|s| *s == Servo::Off));
    }

    #[test]
    fn bad_commands_are_refused_with_a_reason_and_change_nothing() {
        let mut f = Faults::default();
        let u = [0.0; 7];
        assert!(matches!(f.inject(101.0, 1.0, 1.0, &u), Reply::Unsupported(reason::UNIT, _)));
        assert!(matches!(f.inject(102.0, 3.0, 1.0, &u), Reply::Unsupported(reason::TYPE, _)));
        assert!(matches!(f.inject(102.0, 1.5, 1.0, &u), Reply::Unsupported(reason::TYPE, _)));
        assert!(matches!(f.inject(102.0, 1.0, 8.0, &u), Reply::Denied(reason::INSTANCE, _)));
        assert!(matches!(f.inject(102.0, 1.0, -1.0, &u), Reply::Denied(reason::INSTANCE, _)));
        assert!(matches!(f.inject(102.0, 1.0, f32::NAN, &u), Reply::Denied(reason::INSTANCE, _)));
        assert!(matches!(f.inject(f32::NAN, 1.0, 1.0, &u), Reply::Unsupported(..)));
        assert!(!f.any());
    }

    #[test]
    fn stuck_moment_and_outputs() {
        let b = DMatrix::from_fn(3, 7, |r, c| (r * 7 + c) as f64);
        let mut f = Faults::default();
        let u = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0];
        let _ = f.inject(102.0, 2.0, 7.0, &u);
        let _ = f.inject(102.0, 1.0, 2.0, &u);
        let est = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.8];
        let (eff, off) = f.allocation_inputs(&est, &b);
        assert_eq!(eff.as_slice(), &[1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0]);
        let off = off.unwrap();
        for r in 0..3 {
            assert!((off[r] - b[(r, 6)] * 0.8 * 5.0).abs() < 1e-12);
        }
        let mut cmd = [9.0; 7];
        f.apply(&mut cmd, &[0.0; 7]);
        assert_eq!(cmd, [9.0, 0.0, 9.0, 9.0, 9.0, 9.0, 5.0]);
        assert!(Faults::default().allocation_inputs(&est, &b).1.is_none());
    }
}
