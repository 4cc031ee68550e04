//! The board's rules (firmware/PROTOCOL.md, "Board rules"), as pure
//! logic: what a frame does to the held set-point, the answer it gets, and
//! the vent rule (no valid frame for `vent_timeout_ms`: 0 kPa). The
//! simulator runs this; the Arduino sketch mirrors it line for line.

use crate::frame::Packet;
use crate::msg::{BoardConfig, BoardMsg, ErrorCode, HostMsg, Status, flags};

/// What the plant behind the board must do for a handled frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Nothing new: answer with the last readings.
    Hold,
    /// Drive the output to this set-point (0.01 kPa), then read the sensors.
    Set(u16),
    /// A run begins with this seed (a simulated plant restarts), then read the sensors.
    Begin(u64),
}

/// The answer a handled frame needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// A STATUS, after the plant did `Action`.
    Status(Action),
    /// An ERROR (nothing changed).
    Error(BoardMsg),
}

/// The board's state.
#[derive(Debug, Clone)]
pub struct Board {
    config: Option<BoardConfig>,
    setpoint: u16,
    vented: bool,
    last_valid_ms: u64,
    /// Frames that failed decoding (garbage, checksum): dropped without an answer.
    pub bad_frames: u64,
}

impl Default for Board {
    fn default() -> Self {
        Self::new()
    }
}

impl Board {
    /// After power-up: not configured, vented, 0 kPa.
    pub fn new() -> Self {
        Self { config: None, setpoint: 0, vented: true, last_valid_ms: 0, bad_frames: 0 }
    }

    /// A checked packet at time `now_ms`.
    pub fn handle(&mut self, now_ms: u64, p: &Packet) -> Answer {
        let msg = match HostMsg::parse(p) {
            Ok(m) => m,
            Err(e) => return Answer::Error(e.reply()),
        };
        let refuse = |code: ErrorCode, detail: u8| Answer::Error(BoardMsg::Error { code: code as u8, detail });
        let action = match msg {
            HostMsg::Config(c) => {
                if !c.valid() {
                    return refuse(ErrorCode::BadConfig, 0);
                }
                self.config = Some(c);
                Action::Hold
            }
            HostMsg::Setpoint { centi_kpa } => {
                let Some(c) = self.config else { return refuse(ErrorCode::NotConfigured, 0) };
                if centi_kpa > c.full_scale_centi_kpa {
                    return refuse(ErrorCode::OutOfRange, 0);
                }
                self.setpoint = centi_kpa;
                self.vented = false;
                Action::Set(centi_kpa)
            }
            HostMsg::Heartbeat => Action::Hold,
            HostMsg::Begin { seed } => Action::Begin(seed),
        };
        self.last_valid_ms = now_ms;
        Answer::Status(action)
    }

    /// A chunk that did not decode.
    pub fn bad_frame(&mut self) {
        self.bad_frames += 1;
    }

    /// The vent rule, checked often: returns true when it vents now.
    pub fn tick(&mut self, now_ms: u64) -> bool {
        let Some(c) = self.config else { return false };
        if !self.vented && now_ms.saturating_sub(self.last_valid_ms) > u64::from(c.vent_timeout_ms) {
            self.vented = true;
            self.setpoint = 0;
            return true;
        }
        false
    }

    /// The set-point held (0.01 kPa): 0 while vented.
    pub fn setpoint(&self) -> u16 {
        if self.vented { 0 } else { self.setpoint }
    }

    /// The output counts for the DAC/PWM.
    pub fn output(&self) -> u16 {
        match self.config {
            Some(c) if !self.vented => c.counts(self.setpoint),
            Some(c) => c.output_zero,
            None => 0,
        }
    }

    /// Whether the output is vented.
    pub fn vented(&self) -> bool {
        self.vented
    }

    /// The STATUS with these readings (Pa, rad; `None` for a missing sensor).
    pub fn status(&self, pressure_pa: Option<f64>, angle_rad: Option<f64>) -> Status {
        let mut f = 0;
        if self.config.is_some() {
            f |= flags::CONFIGURED;
        }
        if self.vented {
            f |= flags::VENTED;
        }
        if pressure_pa.is_some() {
            f |= flags::HAS_PRESSURE;
        }
        if angle_rad.is_some() {
            f |= flags::HAS_ANGLE;
        }
        Status {
            flags: f,
            setpoint_centi_kpa: self.setpoint(),
            pressure_centi_kpa: pressure_pa.map_or(0, crate::msg::centi_kpa),
            angle_urad: angle_rad.map_or(0, |a| (a * 1e6).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: BoardConfig = BoardConfig { vent_timeout_ms: 300, full_scale_centi_kpa: 10_000, output_max: 4095, output_zero: 0 };

    fn pkt(m: HostMsg, seq: u16) -> Packet {
        m.packet(seq)
    }

    #[test]
    fn refuses_setpoints_until_configured_then_holds_them() {
        let mut b = Board::new();
        assert_eq!(
            b.handle(0, &pkt(HostMsg::Setpoint { centi_kpa: 100 }, 1)),
            Answer::Error(BoardMsg::Error { code: ErrorCode::NotConfigured as u8, detail: 0 })
        );
        assert_eq!(b.output(), 0);
        assert_eq!(b.handle(1, &pkt(HostMsg::Config(CFG), 2)), Answer::Status(Action::Hold));
        assert_eq!(b.handle(2, &pkt(HostMsg::Setpoint { centi_kpa: 2500 }, 3)), Answer::Status(Action::Set(2500)));
        assert_eq!(b.output(), 1024); // 25 kPa of 100 on 12 bits: 1023.75 rounded
        assert!(matches!(b.handle(3, &pkt(HostMsg::Setpoint { centi_kpa: 10_001 }, 4)), Answer::Error(_)));
        assert_eq!(b.setpoint(), 2500);
    }

    #[test]
    fn vents_when_frames_stop_and_a_setpoint_resumes() {
        let mut b = Board::new();
        b.handle(0, &pkt(HostMsg::Config(CFG), 1));
        b.handle(0, &pkt(HostMsg::Setpoint { centi_kpa: 3000 }, 2));
        assert!(!b.tick(200));
        b.handle(250, &pkt(HostMsg::Heartbeat, 3));
        assert!(!b.tick(550));
        assert!(b.tick(551));
        assert!(!b.tick(600), "vents once");
        assert_eq!((b.setpoint(), b.output(), b.vented()), (0, 0, true));
        assert_eq!(b.status(None, None).flags, flags::CONFIGURED | flags::VENTED);
        // a heartbeat alone does not restore pressure; a set-point does
        b.handle(700, &pkt(HostMsg::Heartbeat, 4));
        assert!(b.vented());
        b.handle(710, &pkt(HostMsg::Setpoint { centi_kpa: 1000 }, 5));
        assert_eq!(b.output(), 410);
    }

    #[test]
    fn bad_configs_and_versions_are_refused() {
        let mut b = Board::new();
        let bad = BoardConfig { output_max: 0, ..CFG };
        assert!(matches!(b.handle(0, &pkt(HostMsg::Config(bad), 1)), Answer::Error(BoardMsg::Error { code: 5, .. })));
        let mut p = pkt(HostMsg::Heartbeat, 2);
        p.version = 9;
        assert_eq!(b.handle(0, &p), Answer::Error(BoardMsg::Error { code: 1, detail: 1 }));
        assert_eq!(b.handle(0, &Packet::new(0x7f, 3, &[])), Answer::Error(BoardMsg::Error { code: 2, detail: 0x7f }));
        assert_eq!(b.handle(0, &Packet::new(0x02, 3, &[1])), Answer::Error(BoardMsg::Error { code: 3, detail: 0x02 }));
    }
}
