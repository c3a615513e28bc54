//! The gateway's state machine: one decoded message in, the messages to send
//! out, no I/O (the runner does that). Lockstep: every HIL_STATE_QUATERNION
//! yields exactly one HIL_ACTUATOR_CONTROLS (plus an ACTUATOR_OUTPUT_STATUS),
//! including a state that is refused, which gets the last good command.
//!
//! The core does not know which link a message came on: every outgoing message
//! carries a [`Route`] (back to the sender, to the ground station, to the
//! simulator, to all) and the runner maps that onto its links.

use crate::faults::{Faults, Reply, Servo};
use crate::framing::Frame;
use crate::mapping::{self, N_SURFACES, StateLimits};
use crate::params::{self, ParamError, Params};
use arrayvec::ArrayString;
use mavlink::dialects::common::*;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Status;
use rftca::fdi::FdiConfig;
use rftca::flight_control::FlightControl;
use rftca::simulation::actuators::ActuatorModel;
use std::fmt::Write;
use std::time::{Duration, Instant};
use tracing::{debug, info, warn};

/// Where an outgoing message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Back on the link the handled message came from (an answer).
    Reply,
    /// Back on that link and to the ground station (once, when it is the sender):
    /// what the requester is told and every ground station should hear.
    Notice,
    /// To the ground station only: telemetry, the fault state, change notices.
    Gcs,
    /// To the simulator only (the surfaces to neutral on a state timeout).
    Sim,
    /// To every link (HEARTBEAT, the state timeout).
    All,
}

/// An outgoing message and its route.
#[derive(Debug, Clone)]
pub struct Out {
    pub route: Route,
    pub msg: MavMessage,
}

fn push(out: &mut Vec<Out>, route: Route, msg: MavMessage) {
    out.push(Out { route, msg });
}

#[derive(Debug, Clone)]
pub struct Config {
    pub system_id: u8,
    pub component_id: u8,
    /// Trim angle of attack subtracted from the measured α (deg).
    pub trim_alpha: f64,
    /// No state for longer than this: surfaces to neutral.
    pub state_timeout: Duration,
    pub limits: StateLimits,
    /// Ground-station telemetry (ATTITUDE, VFR_HUD, SERVO_OUTPUT_RAW,
    /// ACTUATOR_OUTPUT_STATUS) at most once per this much simulated time (µs),
    /// taken from the states' `time_usec`.
    pub telemetry_period_us: u64,
}

/// 20 Hz of simulated time: every 5th state of a 100 Hz lockstep simulator.
pub const DEFAULT_TELEMETRY_PERIOD_US: u64 = 50_000;

impl Default for Config {
    fn default() -> Self {
        Self {
            system_id: 1,
            component_id: 1,
            trim_alpha: 0.0,
            state_timeout: Duration::from_millis(500),
            limits: StateLimits::default(),
            telemetry_period_us: DEFAULT_TELEMETRY_PERIOD_US,
        }
    }
}

/// Counters, reported in the log when a connection ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    pub states: u64,
    pub ignored_states: u64,
    pub allocation_errors: u64,
    pub fallbacks: u64,
    pub timeouts: u64,
    pub manual: u64,
    pub commands: u64,
    pub params_refused: u64,
    pub other: u64,
}

pub struct Gateway {
    cfg: Config,
    af: Airframe,
    fc: FlightControl,
    pub params: Params,
    pub faults: Faults,
    /// Last MANUAL_CONTROL axes (x, y, r), scaled at use so REF_* changes apply.
    manual: Option<(i16, i16, i16)>,
    neutral: Vec<f64>,
    /// Last command sent (deg), after failure emulation.
    last_u: Vec<f64>,
    last_time_usec: u64,
    last_state: Option<Instant>,
    last_heartbeat: Option<Instant>,
    /// `time_usec` of the state that last produced telemetry.
    last_telemetry_usec: Option<u64>,
    timed_out: bool,
    /// Fault flags already reported by STATUSTEXT.
    fdi_flags: u32,
    pub stats: Stats,
    /// Buffers of the per-state path, reused so that a state → command makes no
    /// heap allocation (issue 12; tests/allocation_free.rs counts): x, r, the
    /// effectiveness and offset moment for the allocator, the command as sent.
    x: DVector<f64>,
    r: DVector<f64>,
    eff: DVector<f64>,
    offset: DVector<f64>,
    u_sent: DVector<f64>,
    u_buf: Vec<f64>,
}

/// NAMED_VALUE_FLOAT names of the effectiveness, `EFF_1`..`EFF_7`.
const EFF_NAMES: [&str; N_SURFACES] = ["EFF_1", "EFF_2", "EFF_3", "EFF_4", "EFF_5", "EFF_6", "EFF_7"];

const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

impl Gateway {
    pub fn new(af: &Airframe, mut fc: FlightControl, params: Params, cfg: Config) -> Self {
        if fc.fdi().is_none() {
            // On-board fault detection (issue 11), used while FDI = 1.
            let mut f = FdiConfig::for_airframe(af);
            if !fc.rate_limits {
                f.actuators = ActuatorModel::IDEAL;
            }
            fc.enable_fdi(f);
        }
        let neutral: Vec<f64> = af.u_neutral().iter().copied().collect();
        Self {
            cfg,
            af: af.clone(),
            fc,
            params,
            faults: Faults::default(),
            manual: None,
            last_u: neutral.clone(),
            neutral,
            last_time_usec: 0,
            last_state: None,
            last_heartbeat: None,
            last_telemetry_usec: None,
            timed_out: false,
            fdi_flags: 0,
            stats: Stats::default(),
            x: DVector::zeros(5),
            r: DVector::zeros(3),
            eff: DVector::from_element(N_SURFACES, 1.0),
            offset: DVector::zeros(3),
            u_sent: DVector::from_element(N_SURFACES, 0.0),
            u_buf: vec![0.0; N_SURFACES],
        }
    }

    pub fn last_command(&self) -> &[f64] {
        &self.last_u
    }

    pub fn timed_out(&self) -> bool {
        self.timed_out
    }

    /// References r = [α_ref, β_ref, p_ref] now (zero until MANUAL_CONTROL arrives).
    pub fn references(&self) -> [f64; 3] {
        match self.manual {
            None => [0.0; 3],
            Some((x, y, r)) => {
                mapping::refs_from_manual(&MANUAL_CONTROL_DATA { x, y, r, ..Default::default() }, &self.params.scales)
            }
        }
    }

    /// A (re)connection: the state timer starts now, heartbeat at once; a new
    /// simulator session starts with its surfaces at neutral (stuck ones stay).
    pub fn connected(&mut self, now: Instant) {
        self.last_state = Some(now);
        self.last_heartbeat = None;
        self.timed_out = false;
        self.fc.reset();
        let mut u = self.neutral.clone();
        self.faults.apply(&mut u, &self.neutral);
        self.last_u = u;
    }

    /// Rate-limited allocation (physical actuators, the default) or not
    /// (`--ideal-actuators`).
    pub fn rate_limits(&self) -> bool {
        self.fc.rate_limits
    }

    /// With rate limits, no surface moves more than rate·Ts from the last
    /// command sent: the allocator already keeps its own output so, and this
    /// covers the failure emulation's jumps (OFF to neutral, STUCK released).
    fn rate_limit(&self, u: &mut [f64]) {
        if !self.fc.rate_limits {
            return;
        }
        for ((v, last), s) in u.iter_mut().zip(&self.last_u).zip(&self.af.surfaces) {
            let step = s.rate * self.af.ts;
            *v = v.clamp(last - step, last + step).clamp(s.min, s.max);
        }
    }

    fn for_system(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.cfg.system_id
    }

    /// MAVLink addressing: target system 0 or ours, and target component 0 (every
    /// component) or ours.
    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        self.for_system(target_system) && (target_component == 0 || target_component == self.cfg.component_id)
    }

    fn normalized(&self) -> [f32; N_SURFACES] {
        let mut n = [0.0; N_SURFACES];
        for ((n, u), s) in n.iter_mut().zip(&self.last_u).zip(&self.af.surfaces) {
            *n = mapping::normalize(*u, s.min, s.max);
        }
        n
    }

    fn controls(&self, route: Route, time_usec: u64, out: &mut Vec<Out>) {
        push(out, route, mapping::actuator_controls(time_usec, &self.normalized()));
        push(out, route, mapping::actuator_output_status(time_usec, &self.last_u));
    }

    /// Answer a state with the last good command (lockstep is kept whatever happens).
    pub fn last_command_reply(&self, time_usec: u64, out: &mut Vec<Out>) {
        self.controls(Route::Reply, time_usec, out);
    }

    /// The effectiveness the allocator uses (EFF_i, 0 for a failed servo) and
    /// the failed servos, for the ground station: NAMED_VALUE_FLOAT `EFF_1`..`EFF_7`,
    /// NAMED_VALUE_INT `SRV_OFF` and `SRV_STUCK` (bit i−1 for servo i).
    pub fn fault_state(&self, out: &mut Vec<Out>) {
        let t = (self.last_time_usec / 1000) as u32;
        // As Faults::allocation_inputs, without its heap vectors (this runs with the heartbeat).
        let eff: [f64; N_SURFACES] =
            std::array::from_fn(|i| if self.faults.servo[i] == Servo::Ok { self.params.eff[i] } else { 0.0 });
        for (i, e) in eff.iter().enumerate() {
            let msg = match EFF_NAMES.get(i) {
                Some(name) => mapping::named_float(t, name, *e as f32),
                None => mapping::named_float(t, &format!("EFF_{}", i + 1), *e as f32),
            };
            push(out, Route::Gcs, msg);
        }
        let mask = |f: fn(&Servo) -> bool| {
            self.faults.servo.iter().enumerate().filter(|(_, s)| f(s)).fold(0i32, |m, (i, _)| m | (1 << i))
        };
        push(out, Route::Gcs, mapping::named_int(t, "SRV_OFF", mask(|s| *s == Servo::Off)));
        push(out, Route::Gcs, mapping::named_int(t, "SRV_STUCK", mask(|s| matches!(s, Servo::Stuck(_)))));
    }

    pub fn handle(&mut self, frame: &Frame, now: Instant, out: &mut Vec<Out>) {
        match &frame.msg {
            MavMessage::HIL_STATE_QUATERNION(m) => self.on_state(m, now, out),
            MavMessage::MANUAL_CONTROL(m) => {
                if self.for_system(m.target) {
                    self.stats.manual += 1;
                    self.manual = Some((m.x, m.y, m.r));
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                if self.for_us(c.target_system, c.target_component) {
                    self.on_command(c, frame, out);
                }
            }
            MavMessage::PARAM_REQUEST_LIST(p) => {
                if self.for_us(p.target_system, p.target_component) {
                    for i in 0..self.params.count() {
                        push(out, Route::Reply, self.param_value(i));
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(p) => {
                if self.for_us(p.target_system, p.target_component) {
                    let index = if p.param_index >= 0 {
                        Some(p.param_index as usize).filter(|i| *i < self.params.count())
                    } else {
                        Params::index_of(&mapping::param_name(&p.param_id[..]))
                    };
                    match index {
                        Some(i) => push(out, Route::Reply, self.param_value(i)),
                        None => debug!("PARAM_REQUEST_READ for an unknown parameter"),
                    }
                }
            }
            MavMessage::PARAM_SET(p) => {
                if self.for_us(p.target_system, p.target_component) {
                    self.on_param_set(p, out);
                }
            }
            MavMessage::MISSION_REQUEST_LIST(m) => {
                // Ground stations download the mission at connect: there is none.
                if self.for_us(m.target_system, m.target_component) {
                    let (sys, comp) = (frame.header.system_id.min(255) as u8, frame.header.component_id);
                    push(out, Route::Reply, mapping::mission_count_empty(sys, comp, m.mission_type));
                }
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                if self.for_us(f.target_system, f.target_component) {
                    let (sys, comp) = (frame.header.system_id.min(255) as u8, frame.header.component_id);
                    if let Some(nak) = mapping::ftp_nak(f, sys, comp) {
                        push(out, Route::Reply, nak);
                    }
                }
            }
            MavMessage::HEARTBEAT(_) => {}
            _ => self.stats.other += 1,
        }
    }

    fn param_value(&self, i: usize) -> MavMessage {
        let v = self.params.get(i).unwrap_or(0.0) as f32;
        mapping::param_value(params::NAMES[i.min(params::NAMES.len() - 1)], v, i as u16, self.params.count() as u16)
    }

    fn on_param_set(&mut self, p: &PARAM_SET_DATA, out: &mut Vec<Out>) {
        let name = mapping::param_name(&p.param_id[..]);
        let int_type =
            !matches!(p.param_type, MavParamType::MAV_PARAM_TYPE_REAL32 | MavParamType::MAV_PARAM_TYPE_REAL64);
        let value = params::decode_value(p.param_value, int_type);
        let before = Params::index_of(&name).and_then(|i| self.params.get(i));
        match self.params.set(&name, value) {
            Ok(i) => {
                info!("parameter {name} = {value}");
                // The new value to the sender and, as a change notice, to the ground station.
                push(out, Route::Notice, self.param_value(i));
                if before != Some(value) {
                    let was = before.map(|b| format!(" (was {})", b as f32)).unwrap_or_default();
                    let text = format!("RFTCA: {name} = {}{was}", value as f32);
                    push(out, Route::Gcs, mapping::statustext(MavSeverity::MAV_SEVERITY_INFO, &text));
                    if name.starts_with("EFF_") {
                        self.fault_state(out);
                    }
                }
            }
            Err(e) => {
                self.stats.params_refused += 1;
                warn!("PARAM_SET: {e}");
                push(out, Route::Notice, mapping::statustext(MavSeverity::MAV_SEVERITY_WARNING, &e.to_string()));
                if let ParamError::OutOfRange { name, .. } = e {
                    // The protocol answers with the value that stands.
                    if let Some(i) = Params::index_of(name) {
                        push(out, Route::Reply, self.param_value(i));
                    }
                }
            }
        }
    }

    fn on_command(&mut self, c: &COMMAND_LONG_DATA, frame: &Frame, out: &mut Vec<Out>) {
        self.stats.commands += 1;
        let (sys, comp) = (frame.header.system_id.min(255) as u8, frame.header.component_id);
        let ack = |result| mapping::command_ack(c.command, result, 0, sys, comp);
        // What ground stations ask for first: the autopilot's version and capabilities.
        #[allow(deprecated)] // MAVProxy and older ground stations still send it
        let capabilities = MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES;
        let wants_version =
            c.command == capabilities || (c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 148.0);
        if wants_version {
            push(out, Route::Reply, ack(MavResult::MAV_RESULT_ACCEPTED));
            push(out, Route::Reply, mapping::autopilot_version(self.cfg.system_id));
            return;
        }
        if c.command != MavCmd::MAV_CMD_INJECT_FAILURE {
            debug!("command {:?} unsupported", c.command);
            push(out, Route::Reply, ack(MavResult::MAV_RESULT_UNSUPPORTED));
            return;
        }
        let reply = self.faults.inject(c.param1, c.param2, c.param3, &self.last_u);
        let (result, code, text, sev) = match reply {
            Reply::Accepted(t) => {
                info!("failure injected: {t}");
                (MavResult::MAV_RESULT_ACCEPTED, 0, format!("failure injected: {t}"), MavSeverity::MAV_SEVERITY_WARNING)
            }
            Reply::Denied(code, t) => {
                warn!("failure injection denied: {t}");
                (MavResult::MAV_RESULT_DENIED, code, t, MavSeverity::MAV_SEVERITY_ERROR)
            }
            Reply::Unsupported(code, t) => {
                warn!("failure injection unsupported: {t}");
                (MavResult::MAV_RESULT_UNSUPPORTED, code, t, MavSeverity::MAV_SEVERITY_ERROR)
            }
        };
        push(out, Route::Reply, mapping::command_ack(c.command, result, code, sys, comp));
        push(out, Route::Notice, mapping::statustext(sev, &text));
        if result == MavResult::MAV_RESULT_ACCEPTED {
            self.fault_state(out);
        }
    }

    /// Ground-station telemetry from a good state, at most once per
    /// `telemetry_period_us` of simulated time (a clock that goes back restarts it).
    fn telemetry(&mut self, m: &HIL_STATE_QUATERNION_DATA, out: &mut Vec<Out>) {
        let due = match self.last_telemetry_usec {
            None => true,
            Some(t) => m.time_usec < t || m.time_usec - t >= self.cfg.telemetry_period_us,
        };
        if !due {
            return;
        }
        self.last_telemetry_usec = Some(m.time_usec);
        push(out, Route::Gcs, mapping::attitude(m));
        push(out, Route::Gcs, mapping::vfr_hud(m));
        push(out, Route::Gcs, mapping::servo_output_raw(m.time_usec, &self.normalized()));
        push(out, Route::Gcs, mapping::actuator_output_status(m.time_usec, &self.last_u));
    }

    /// The estimator's bank update for the last state (issue 12: off the state → command
    /// path; `FlightControl::step_fdi_command`), once its command has been sent, and the
    /// announcements of any declaration it made. The runner calls it after sending; a state
    /// that finds it still pending runs it first. Nothing when none is pending.
    pub fn finish_state(&mut self, out: &mut Vec<Out>) {
        if self.fc.fdi().is_some_and(|f| f.pending()) {
            self.fc.finish_fdi();
            self.report_fdi(out);
        }
    }

    fn on_state(&mut self, m: &HIL_STATE_QUATERNION_DATA, now: Instant, out: &mut Vec<Out>) {
        self.finish_state(out);
        let x = match mapping::state_from_hil(m, self.cfg.trim_alpha, &self.cfg.limits) {
            Ok(x) => x,
            Err(e) => {
                self.stats.ignored_states += 1;
                let n = self.stats.ignored_states;
                if n <= 5 || n.is_multiple_of(1000) {
                    warn!("state at t={} us ignored ({e}); {n} ignored so far, last good command stands", m.time_usec);
                }
                self.controls(Route::Reply, m.time_usec, out);
                return;
            }
        };
        self.stats.states += 1;
        self.last_state = Some(now);
        self.last_time_usec = m.time_usec;
        if self.timed_out {
            self.timed_out = false;
            info!("state resumed");
            push(out, Route::Notice, mapping::statustext(MavSeverity::MAV_SEVERITY_INFO, "RFTCA: state resumed"));
        }
        self.fc.rho = self.params.rho;
        self.fc.set_method(self.params.method);
        let stuck = self.faults.allocation_inputs_into(&self.params.eff, &self.af.b, &mut self.eff, &mut self.offset);
        let offset = stuck.then_some(&self.offset);
        self.x.copy_from_slice(&x);
        self.r.copy_from_slice(&self.references());
        let result = if self.params.fdi {
            // Told values (EFF_i set, a servo failure injected) override the estimate.
            let overrides: [Option<f64>; N_SURFACES] = std::array::from_fn(|i| {
                (self.params.told[i] || self.faults.servo[i] != crate::faults::Servo::Ok).then_some(self.eff[i])
            });
            self.fc.step_fdi_command(&self.x, &self.r, &overrides, offset)
        } else {
            self.fc.step_with_offset(&self.x, &self.r, &self.eff, offset)
        };
        let mut u = std::mem::take(&mut self.u_buf); // an empty Vec in its place: no allocation
        match result {
            Ok(o) if o.allocation.u.len() == N_SURFACES && o.allocation.u.iter().all(|v| v.is_finite()) => {
                if o.allocation.status == Status::Fallback {
                    self.stats.fallbacks += 1;
                }
                u.copy_from_slice(o.allocation.u.as_slice());
                self.faults.apply(&mut u, &self.neutral);
                self.rate_limit(&mut u);
                self.u_sent.copy_from_slice(&u);
                self.fc.commanded(&self.u_sent);
                std::mem::swap(&mut self.last_u, &mut u);
                self.report_fdi(out);
            }
            Ok(_) => {
                self.stats.allocation_errors += 1;
                warn!("allocation returned an unusable command; last good command stands");
            }
            Err(e) => {
                self.stats.allocation_errors += 1;
                warn!("allocation refused: {e}; last good command stands");
            }
        }
        self.u_buf = u;
        self.controls(Route::Reply, m.time_usec, out);
        self.telemetry(m, out);
    }

    /// Mirror the estimates into EFF_HAT_i and announce new declarations.
    fn report_fdi(&mut self, out: &mut Vec<Out>) {
        let Some(f) = self.fc.fdi() else { return };
        if !self.params.fdi {
            // The estimator only runs while FDI = 1, so EFF_HAT_i already holds its
            // estimates (and eff_hat() would allocate on every state).
            self.fdi_flags = 0;
            return;
        }
        for (p, h) in self.params.eff_hat.iter_mut().zip(f.eff_hat_iter()) {
            *p = h;
        }
        let hat = &self.params.eff_hat;
        let flags = f.fault_flags();
        let new = flags & !self.fdi_flags;
        // The texts are formatted on the stack (a STATUSTEXT holds 50 bytes): a declaration
        // allocates nothing either (issue 12).
        for i in (0..N_SURFACES).filter(|i| new & (1 << i) != 0) {
            let mut text = ArrayString::<64>::new();
            let _ = write!(text, "RFTCA FDI: servo {} fault, eff {:.2}", i + 1, hat[i]);
            if let Some(p) = f.position_estimate(i) {
                let _ = write!(text, ", at {p:.1} deg");
            }
            warn!("{text}");
            push(out, Route::Notice, mapping::statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &text));
        }
        // A declaration withdrawn (the data show the surface healthy again).
        let cleared = if self.params.fdi { self.fdi_flags & !flags } else { 0 };
        for i in (0..N_SURFACES).filter(|i| cleared & (1 << i) != 0) {
            let mut text = ArrayString::<64>::new();
            let _ = write!(text, "RFTCA FDI: servo {} healthy, eff {:.2}", i + 1, hat[i]);
            info!("{text}");
            push(out, Route::Notice, mapping::statustext(MavSeverity::MAV_SEVERITY_NOTICE, &text));
        }
        self.fdi_flags = flags;
    }

    /// Time-driven duties: HEARTBEAT (and the fault state to the ground
    /// station) at 1 Hz, the state timeout.
    pub fn tick(&mut self, now: Instant, out: &mut Vec<Out>) {
        if self.last_heartbeat.is_none_or(|t| now.duration_since(t) >= HEARTBEAT_PERIOD) {
            self.last_heartbeat = Some(now);
            push(out, Route::All, mapping::heartbeat(self.timed_out));
            self.fault_state(out);
        }
        let Some(last) = self.last_state else { return };
        if !self.timed_out && now.duration_since(last) > self.cfg.state_timeout {
            self.timed_out = true;
            self.stats.timeouts += 1;
            let secs = self.cfg.state_timeout.as_secs_f64();
            warn!("no state for {secs:.2} s: surfaces to neutral");
            let mut u = self.neutral.clone();
            self.faults.apply(&mut u, &self.neutral);
            self.last_u = u;
            self.fc.reset();
            self.controls(Route::Sim, self.last_time_usec, out);
            push(
                out,
                Route::All,
                mapping::statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("RFTCA: no state for {secs:.2} s, surfaces neutral"),
                ),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::RefScales;
    use mavlink::Message;
    use mavlink::{MavHeader, MavlinkVersion};
    use rftca::allocation::Method;
    use rftca::controller::VirtualController;

    fn gw(method: Method) -> Gateway {
        let af = Airframe::admire();
        let fc = FlightControl::new(&af, VirtualController::from_airframe(&af).unwrap(), method);
        let params = Params::new(af.rho, method, RefScales::default());
        Gateway::new(&af, fc, params, Config::default())
    }

    fn frame(msg: MavMessage) -> Frame {
        Frame { header: MavHeader { system_id: 200, component_id: 3, sequence: 0 }, version: MavlinkVersion::V2, msg }
    }

    fn state(t: u64, alpha_deg: f64, p: f32) -> MavMessage {
        let a = alpha_deg.to_radians();
        MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
            time_usec: t,
            attitude_quaternion: [1.0, 0.0, 0.0, 0.0],
            rollspeed: p,
            vx: (30000.0 * a.cos()) as i16,
            vz: (30000.0 * a.sin()) as i16,
            ..Default::default()
        })
    }

    fn controls_of(out: &[Out]) -> Vec<&HIL_ACTUATOR_CONTROLS_DATA> {
        out.iter()
            .filter_map(|m| match &m.msg {
                MavMessage::HIL_ACTUATOR_CONTROLS(c) => Some(c),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn one_state_one_command_time_echoed() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        for k in 0..20u64 {
            let mut out = vec![];
            g.handle(&frame(state(1000 + k * 10_000, 1.0, 0.01)), t0, &mut out);
            let c = controls_of(&out);
            assert_eq!(c.len(), 1);
            assert_eq!(c[0].time_usec, 1000 + k * 10_000);
            assert!(c[0].controls[..7].iter().all(|v| v.abs() <= 1.0));
            assert!(c[0].controls[..7].iter().any(|v| *v != 0.0));
        }
        assert_eq!(g.stats.states, 20);
    }

    /// Issue 12: the estimator's GLR bank runs in `finish_state`, after the command, and a
    /// state that finds it pending runs it first. Two gateways on the same states, one
    /// finished after every state (as the runner does) and one never: the first's GLR
    /// statistics and declarations move only in `finish_state`; the second's, one state
    /// later, are the same, both send the same commands, and both announce the same
    /// declarations (these made-up states are no airframe's: the estimator declares).
    #[test]
    fn the_estimators_bank_update_follows_the_command() {
        let (mut g1, mut g2) = (gw(Method::Pinv), gw(Method::Pinv));
        let t0 = Instant::now();
        g1.connected(t0);
        g2.connected(t0);
        let bank = |g: &Gateway| {
            let f = g.fc.fdi().unwrap();
            (f.glr.clone(), f.fault_flags())
        };
        let announced = |out: &[Out]| {
            out.iter()
                .filter(|m| matches!(&m.msg, MavMessage::STATUSTEXT(t) if t.text.starts_with(b"RFTCA FDI")))
                .count()
        };
        let mut last_g1 = bank(&g1);
        let (mut moved, mut n1, mut n2) = (0, 0, 0);
        for k in 0..150u64 {
            let msg =
                frame(state(1000 + k * 10_000, 1.0 + 0.5 * (k as f64 * 0.3).sin(), 0.02 * (k as f32 * 0.2).cos()));
            let (mut o1, mut o2) = (vec![], vec![]);
            g1.handle(&msg, t0, &mut o1);
            g2.handle(&msg, t0, &mut o2);
            assert_eq!(controls_of(&o1)[0].controls, controls_of(&o2)[0].controls, "state {k}");
            // g2 has now run the bank for every state before this one: as g1 after the last.
            assert_eq!(bank(&g2), last_g1, "state {k}");
            assert_eq!(bank(&g1), last_g1, "state {k}: the bank ran before the command");
            assert_eq!(g1.fc.fdi().unwrap().pending(), k > 0, "state {k}: the first state only starts the chain");
            n1 += announced(&o1);
            n2 += announced(&o2);
            let mut o1 = vec![];
            g1.finish_state(&mut o1);
            n1 += announced(&o1);
            assert!(!g1.fc.fdi().unwrap().pending());
            moved += usize::from(bank(&g1) != last_g1);
            last_g1 = bank(&g1);
        }
        let mut o2 = vec![];
        g2.finish_state(&mut o2);
        n2 += announced(&o2);
        assert_eq!(bank(&g2), last_g1);
        let flags = last_g1.1;
        assert!(moved >= 30 && flags != 0, "the bank moved at {moved} of 150 states; flags {flags:#b}");
        assert_eq!((n1, n2), (flags.count_ones() as usize, flags.count_ones() as usize));
    }

    #[test]
    fn nan_state_keeps_the_last_good_command() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        let mut out = vec![];
        g.handle(&frame(state(1, 2.0, 0.05)), t0, &mut out);
        let good = controls_of(&out)[0].controls;
        let mut out = vec![];
        g.handle(&frame(state(2, 2.0, f32::NAN)), t0, &mut out);
        let c = controls_of(&out);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].time_usec, 2);
        assert_eq!(c[0].controls, good);
        assert_eq!(g.stats.ignored_states, 1);
    }

    #[test]
    fn timeout_sends_neutral_and_statustext_once() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        let mut out = vec![];
        g.handle(&frame(state(5, 3.0, 0.1)), t0, &mut out);
        assert!(g.last_command().iter().any(|u| *u != 0.0));
        let mut out = vec![];
        g.tick(t0 + Duration::from_millis(100), &mut out);
        assert!(controls_of(&out).is_empty());
        let mut out = vec![];
        g.tick(t0 + Duration::from_millis(600), &mut out);
        let c = controls_of(&out);
        assert_eq!(c.len(), 1);
        assert!(c[0].controls.iter().all(|v| *v == 0.0));
        assert!(out.iter().any(|m| matches!(m.msg, MavMessage::STATUSTEXT(_))));
        assert!(g.timed_out());
        let mut out = vec![];
        g.tick(t0 + Duration::from_millis(900), &mut out);
        assert!(controls_of(&out).is_empty(), "only once");
        // A state ends the timeout.
        let mut out = vec![];
        g.handle(&frame(state(6, 3.0, 0.1)), t0 + Duration::from_secs(1), &mut out);
        assert!(!g.timed_out());
        assert_eq!(controls_of(&out).len(), 1);
    }

    #[test]
    fn heartbeat_once_per_second() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        let mut n = 0;
        for ms in (0..3000).step_by(10) {
            let mut out = vec![];
            g.tick(t0 + Duration::from_millis(ms), &mut out);
            n += out.iter().filter(|m| matches!(m.msg, MavMessage::HEARTBEAT(_))).count();
        }
        assert_eq!(n, 3);
    }

    fn inject(kind: f32, instance: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            param1: 102.0,
            param2: kind,
            param3: instance,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    fn ack_of(out: &[Out]) -> &COMMAND_ACK_DATA {
        out.iter()
            .find_map(|m| match &m.msg {
                MavMessage::COMMAND_ACK(a) => Some(a),
                _ => None,
            })
            .expect("an ack")
    }

    #[test]
    fn stuck_servo_holds_and_others_compensate() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        let mut out = vec![];
        g.handle(&frame(state(1, 2.0, 0.2)), t0, &mut out);
        let before = g.last_command()[6];
        let mut out = vec![];
        g.handle(&frame(inject(2.0, 7.0)), t0, &mut out);
        let a = ack_of(&out);
        assert_eq!((a.result, a.target_system, a.target_component), (MavResult::MAV_RESULT_ACCEPTED, 200, 3));
        for k in 0..10 {
            let mut out = vec![];
            g.handle(&frame(state(2 + k, 1.0 + k as f64 * 0.1, -0.3)), t0, &mut out);
            assert_eq!(g.last_command()[6], before);
        }
        let mut out = vec![];
        g.handle(&frame(inject(7.0, 7.0)), t0, &mut out);
        assert_eq!(ack_of(&out).result, MavResult::MAV_RESULT_UNSUPPORTED);
        let mut out = vec![];
        g.handle(&frame(inject(1.0, 9.0)), t0, &mut out);
        assert_eq!(ack_of(&out).result, MavResult::MAV_RESULT_DENIED);
    }

    fn param_set(name: &str, value: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    fn values_of(out: &[Out]) -> Vec<(String, f32)> {
        out.iter()
            .filter_map(|m| match &m.msg {
                MavMessage::PARAM_VALUE(p) => Some((mapping::param_name(&p.param_id[..]), p.param_value)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn parameter_protocol() {
        let mut g = gw(Method::Pinv);
        let mut out = vec![];
        g.handle(&frame(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA::default())), Instant::now(), &mut out);
        assert_eq!(values_of(&out).len(), params::NAMES.len());
        assert!(values_of(&out).contains(&("FDI".to_string(), 1.0)), "FDI on by default (--no-fdi or FDI = 0)");
        let mut out = vec![];
        g.handle(&frame(param_set("EFF_HAT_4", 0.5)), Instant::now(), &mut out);
        assert_eq!(values_of(&out), vec![("EFF_HAT_4".to_string(), 1.0)], "read-only: refused");
        assert!(!g.params.told[3]);
        let mut out = vec![];
        g.handle(&frame(param_set("EFF_4", 0.5)), Instant::now(), &mut out);
        assert!(g.params.told[3], "a set EFF_i overrides the estimate");
        assert_eq!(values_of(&out), vec![("EFF_4".to_string(), 0.5)]);
        let mut out = vec![];
        g.handle(&frame(param_set("EFF_4", 2.0)), Instant::now(), &mut out);
        assert_eq!(values_of(&out), vec![("EFF_4".to_string(), 0.5)], "refused, old value answered");
        let mut out = vec![];
        g.handle(&frame(param_set("CA_METHOD", 3.0)), Instant::now(), &mut out);
        assert_eq!(g.params.method, Method::Wls);
        let mut out = vec![];
        let read = PARAM_REQUEST_READ_DATA { param_index: -1, param_id: "CA_METHOD".into(), ..Default::default() };
        g.handle(&frame(MavMessage::PARAM_REQUEST_READ(read)), Instant::now(), &mut out);
        assert_eq!(values_of(&out), vec![("CA_METHOD".to_string(), 3.0)]);
        // Addressed to another system: ignored.
        let mut out = vec![];
        let other = PARAM_REQUEST_LIST_DATA { target_system: 9, target_component: 1 };
        g.handle(&frame(MavMessage::PARAM_REQUEST_LIST(other)), Instant::now(), &mut out);
        assert!(out.is_empty());
    }

    /// Frames with a valid CRC and random payloads, for every message id of the
    /// dialect, through the framer and the gateway: nothing panics, and every
    /// state that decodes is answered exactly once.
    #[test]
    fn random_payloads_of_every_message_id_never_panic() {
        use crate::framing::Framer;
        use mavlink::Message;
        let mut g = gw(Method::Rftca);
        let t0 = Instant::now();
        g.connected(t0);
        let mut framer = Framer::new();
        let mut seed = 0x9E37_79B9u32;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let ids: Vec<u32> = (0..20_000).filter(|id| MavMessage::default_message_from_id(*id).is_some()).collect();
        assert!(ids.len() > 100);
        let (mut states, mut answers) = (0, 0);
        for round in 0..4 {
            for &id in &ids {
                let len = (rnd() % 256) as usize;
                let mut f = vec![0xFD, len as u8, 0, 0, round as u8, 200, 1];
                f.extend_from_slice(&id.to_le_bytes()[..3]);
                f.extend((0..len).map(|_| rnd() as u8));
                let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(id));
                f.extend(crc.to_le_bytes());
                framer.push(&f);
                while let Some(item) = framer.next_frame() {
                    if let Ok(fr) = item {
                        let mut out = vec![];
                        let is_state = matches!(fr.msg, MavMessage::HIL_STATE_QUATERNION(_));
                        g.handle(&fr, t0, &mut out);
                        g.tick(t0, &mut out);
                        if is_state {
                            states += 1;
                            answers += controls_of(&out).len();
                        }
                    }
                }
            }
        }
        assert!(states > 0);
        assert_eq!(states, answers);
    }

    #[test]
    fn manual_control_sets_references_with_current_scales() {
        let mut g = gw(Method::Pinv);
        assert_eq!(g.references(), [0.0; 3]);
        let mc = MANUAL_CONTROL_DATA { x: 500, y: 100, r: -200, target: 1, ..Default::default() };
        g.handle(&frame(MavMessage::MANUAL_CONTROL(mc)), Instant::now(), &mut vec![]);
        assert_eq!(g.references(), [5.0, -1.0, 3.0]);
        g.handle(&frame(param_set("REF_ALPHA_MAX", 20.0)), Instant::now(), &mut vec![]);
        assert_eq!(g.references()[0], 10.0);
    }

    /// Largest |Δu| per sample over a run with big state jumps and every kind
    /// of servo failure switched on and off.
    fn largest_moves(g: &mut Gateway) -> Vec<f64> {
        let t0 = Instant::now();
        g.connected(t0);
        let mut prev = g.last_command().to_vec();
        let mut worst = vec![0.0f64; 7];
        for k in 0..60u64 {
            let mut out = vec![];
            match k {
                10 => g.handle(&frame(inject(1.0, 4.0)), t0, &mut out), // OFF δrie
                20 => g.handle(&frame(inject(0.0, 4.0)), t0, &mut out),
                25 => g.handle(&frame(inject(2.0, 6.0)), t0, &mut out), // STUCK δloe
                40 => g.handle(&frame(inject(0.0, 6.0)), t0, &mut out),
                _ => {}
            }
            let alpha = if (k / 7) % 2 == 0 { 8.0 } else { -6.0 };
            let p = if (k / 5) % 2 == 0 { 0.6 } else { -0.6 };
            g.handle(&frame(state(k + 1, alpha, p)), t0, &mut out);
            let u = g.last_command().to_vec();
            for i in 0..7 {
                worst[i] = worst[i].max((u[i] - prev[i]).abs());
            }
            prev = u;
        }
        worst
    }

    #[test]
    fn rate_limited_by_default_through_failures_and_recoveries() {
        // rate·Ts of SPEC §1: canards 50, elevons 150, rudder 100 deg/s at 0.01 s.
        let step = [0.5, 0.5, 1.5, 1.5, 1.5, 1.5, 1.0];
        for method in [Method::Rftca, Method::Pinv, Method::Wls] {
            let mut g = gw(method);
            assert!(g.rate_limits());
            let worst = largest_moves(&mut g);
            for i in 0..7 {
                assert!(worst[i] <= step[i] + 1e-9, "{method}: surface {} moved {} > {}", i + 1, worst[i], step[i]);
            }
            // The bound is reached: the limits do shape this run.
            assert!((0..7).any(|i| worst[i] > step[i] - 1e-9), "{method}: {worst:?}");
            // The same run without rate limits (`--ideal-actuators`) moves faster.
            let mut ideal = gw(method);
            ideal.fc.rate_limits = false;
            let worst = largest_moves(&mut ideal);
            assert!((0..7).any(|i| worst[i] > 1.5 * step[i]), "{method}: ideal run {worst:?}");
        }
    }

    #[test]
    fn telemetry_to_the_gcs_every_period_of_simulated_time() {
        let mut g = gw(Method::Pinv);
        let t0 = Instant::now();
        g.connected(t0);
        let mut n = 0;
        for k in 0..100u64 {
            let mut out = vec![];
            g.handle(&frame(state(1 + k * 10_000, 1.0, 0.01)), t0, &mut out);
            // The simulator's answers are unchanged: controls and surfaces, as replies.
            assert_eq!(out.iter().filter(|o| o.route == Route::Reply).count(), 2);
            let gcs: Vec<_> = out.iter().filter(|o| o.route == Route::Gcs).collect();
            if !gcs.is_empty() {
                n += 1;
                let names: Vec<_> = gcs.iter().map(|o| o.msg.message_name()).collect();
                assert_eq!(names, ["ATTITUDE", "VFR_HUD", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"]);
            }
        }
        assert_eq!(n, 20, "20 Hz of simulated time from 100 Hz states");
        // A simulator restart (time goes back) restarts the telemetry at once.
        let mut out = vec![];
        g.handle(&frame(state(5, 1.0, 0.01)), t0, &mut out);
        assert!(out.iter().any(|o| o.route == Route::Gcs));
    }

    #[test]
    fn changes_are_announced_to_the_gcs_and_answers_go_back() {
        let mut g = gw(Method::Pinv);
        let mut out = vec![];
        g.handle(&frame(param_set("EFF_7", 0.8)), Instant::now(), &mut out);
        let routes: Vec<_> = out.iter().map(|o| (o.route, o.msg.message_name())).collect();
        assert_eq!(routes[0], (Route::Notice, "PARAM_VALUE"));
        assert_eq!(routes[1], (Route::Gcs, "STATUSTEXT"));
        assert!(routes[2..].iter().all(|r| r.0 == Route::Gcs && r.1.starts_with("NAMED_VALUE")));
        let mut out = vec![];
        g.handle(&frame(inject(1.0, 4.0)), Instant::now(), &mut out);
        assert_eq!((out[0].route, out[0].msg.message_name()), (Route::Reply, "COMMAND_ACK"));
        assert_eq!((out[1].route, out[1].msg.message_name()), (Route::Notice, "STATUSTEXT"));
        let off = out.iter().find_map(|o| match &o.msg {
            MavMessage::NAMED_VALUE_INT(v) if v.name.to_str().ok() == Some("SRV_OFF") => Some(v.value),
            _ => None,
        });
        assert_eq!(off, Some(1 << 3));
        let eff4 = out.iter().find_map(|o| match &o.msg {
            MavMessage::NAMED_VALUE_FLOAT(v) if v.name.to_str().ok() == Some("EFF_4") => Some(v.value),
            _ => None,
        });
        assert_eq!(eff4, Some(0.0));
        // Heartbeat to every link, the state timeout's neutral command to the simulator.
        let t0 = Instant::now();
        g.connected(t0);
        let mut out = vec![];
        g.tick(t0 + Duration::from_secs(1), &mut out);
        assert!(out.iter().any(|o| o.route == Route::All && o.msg.message_name() == "HEARTBEAT"));
        assert!(out.iter().any(|o| o.route == Route::Sim && o.msg.message_name() == "HIL_ACTUATOR_CONTROLS"));
    }

    #[test]
    fn addressing_by_system_and_component() {
        let mut g = gw(Method::Pinv);
        for (sys, comp, answered) in
            [(1, 1, true), (0, 0, true), (1, 0, true), (0, 1, true), (2, 1, false), (1, 50, false)]
        {
            let mut out = vec![];
            let req = PARAM_REQUEST_LIST_DATA { target_system: sys, target_component: comp };
            g.handle(&frame(MavMessage::PARAM_REQUEST_LIST(req)), Instant::now(), &mut out);
            assert_eq!(!out.is_empty(), answered, "{sys}:{comp}");
        }
        // Ground stations' first questions: version, mission, FTP.
        let mut out = vec![];
        let req = COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: 148.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        };
        g.handle(&frame(MavMessage::COMMAND_LONG(req)), Instant::now(), &mut out);
        assert_eq!(ack_of(&out).result, MavResult::MAV_RESULT_ACCEPTED);
        assert!(out.iter().any(|o| o.msg.message_name() == "AUTOPILOT_VERSION"));
        let mut out = vec![];
        let req = MISSION_REQUEST_LIST_DATA { target_system: 1, target_component: 1, ..Default::default() };
        g.handle(&frame(MavMessage::MISSION_REQUEST_LIST(req)), Instant::now(), &mut out);
        assert!(matches!(&out[0].msg, MavMessage::MISSION_COUNT(c) if c.count == 0 && c.target_system == 200));
        let mut out = vec![];
        let mut payload = [0u8; 251];
        payload[..4].copy_from_slice(&[9, 0, 0, 4]); // seq 9, OpenFileRO
        let req = FILE_TRANSFER_PROTOCOL_DATA { target_network: 0, target_system: 1, target_component: 1, payload };
        g.handle(&frame(MavMessage::FILE_TRANSFER_PROTOCOL(req)), Instant::now(), &mut out);
        match &out[0].msg {
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                assert_eq!(&f.payload[..6], &[10, 0, 0, 129, 1, 4]);
                assert_eq!(f.payload[12], 7);
                assert_eq!((f.target_system, f.target_component), (200, 3));
            }
            other => panic!("{other:?}"),
        }
    }
}
