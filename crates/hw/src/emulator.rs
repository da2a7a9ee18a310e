//! An emulated bus of XL430 motors that speaks Dynamixel Protocol 2.0 over a pseudo-terminal.
//!
//! [`Emulator::spawn`] opens a pty pair (`serial2::SerialPort::pair()`), serves the master end
//! from a thread and exposes the slave end's path ([`Emulator::device_path`]): the driver, ROBOTIS's
//! SDK or any serial tool opens that path as if it were a U2D2 adapter.
//!
//! Each motor keeps its control table at the addresses of the e-manual's XL430-W250 / 2XL430-W250
//! page (model number 1090), checks writes the way the firmware does (read-only and undefined
//! addresses, partial items, ranges, the position limits, EEPROM locked while torque is on), and
//! answers after its Return Delay Time. With torque on in position mode it moves towards Goal
//! Position at Profile Velocity (0 = Velocity Limit), limited by Profile Acceleration (0 = none),
//! the trapezoidal profile of the e-manual's "Profile Velocity" section. A hardware error bit in
//! the Shutdown mask turns torque off and sets the alert bit of every status packet until reboot.
//!
//! [`FaultInjector`] adds what a real bus does wrong: dropped, delayed or corrupted status packets
//! (counted or random with a seed), a motor that stops answering, hardware error bits, a finger
//! moved by hand, and [`Emulator::unplug`], which closes the pty so the host sees a hang-up.

use crate::control_table::{self as ct, HardwareErrorBits};
use crate::protocol::{BROADCAST_ID, Decoder, FrameError, Packet, instruction};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serial2::SerialPort;
use std::collections::{BTreeMap, BTreeSet};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Size of the emulated control table; the XL430 table ends at address 661.
const TABLE_LEN: usize = 662;
const STATUS_OK: u8 = 0;
const ERR_RESULT_FAIL: u8 = 1;
const ERR_INSTRUCTION: u8 = 2;
const ERR_CRC: u8 = 3;
const ERR_DATA_RANGE: u8 = 4;
const ERR_DATA_LENGTH: u8 = 5;
const ERR_DATA_LIMIT: u8 = 6;
const ERR_ACCESS: u8 = 7;
const ALERT: u8 = 0x80;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Access {
    Read,
    ReadWrite,
}

/// One control table item of the XL430 (e-manual "Control Table of EEPROM/RAM Area").
struct ItemSpec {
    address: u16,
    size: u16,
    access: Access,
    eeprom: bool,
    default: i64,
    range: (i64, i64),
}

const fn rw(address: u16, size: u16, eeprom: bool, default: i64, min: i64, max: i64) -> ItemSpec {
    ItemSpec { address, size, access: Access::ReadWrite, eeprom, default, range: (min, max) }
}

const fn ro(address: u16, size: u16, eeprom: bool, default: i64) -> ItemSpec {
    ItemSpec { address, size, access: Access::Read, eeprom, default, range: (i64::MIN, i64::MAX) }
}

#[rustfmt::skip]
const ITEMS: &[ItemSpec] = &[
    ro(0, 2, true, ct::MODEL_2XL430_W250 as i64),  // Model Number
    ro(2, 4, true, 0),                             // Model Information
    ro(6, 1, true, 46),                            // Firmware Version
    rw(7, 1, true, 1, 0, 252),                     // ID
    rw(8, 1, true, 1, 0, 7),                       // Baud Rate
    rw(9, 1, true, 250, 0, 254),                   // Return Delay Time, 2 µs
    rw(10, 1, true, 0, 0, 13),                     // Drive Mode
    rw(11, 1, true, 3, 0, 16),                     // Operating Mode
    rw(12, 1, true, 255, 0, 255),                  // Secondary ID
    rw(13, 1, true, 2, 1, 2),                      // Protocol Type
    rw(20, 4, true, 0, -1_044_479, 1_044_479),     // Homing Offset
    rw(24, 4, true, 10, 0, 1023),                  // Moving Threshold
    rw(31, 1, true, 72, 0, 100),                   // Temperature Limit
    rw(32, 2, true, 140, 60, 140),                 // Max Voltage Limit
    rw(34, 2, true, 60, 60, 140),                  // Min Voltage Limit
    rw(36, 2, true, 885, 0, 885),                  // PWM Limit
    rw(44, 4, true, 265, 0, 1023),                 // Velocity Limit
    rw(48, 4, true, 4095, 0, 4095),                // Max Position Limit
    rw(52, 4, true, 0, 0, 4095),                   // Min Position Limit
    rw(60, 1, true, 0, 0, 3),                      // Startup Configuration
    rw(63, 1, true, 52, 0, 255),                   // Shutdown
    rw(64, 1, false, 0, 0, 1),                     // Torque Enable
    rw(65, 1, false, 0, 0, 1),                     // LED
    rw(68, 1, false, 2, 0, 2),                     // Status Return Level
    ro(69, 1, false, 0),                           // Registered Instruction
    ro(70, 1, false, 0),                           // Hardware Error Status
    rw(76, 2, false, 1000, 0, 16383),              // Velocity I Gain
    rw(78, 2, false, 100, 0, 16383),               // Velocity P Gain
    rw(80, 2, false, 4000, 0, 16383),              // Position D Gain
    rw(82, 2, false, 0, 0, 16383),                 // Position I Gain
    rw(84, 2, false, 640, 0, 16383),               // Position P Gain
    rw(88, 2, false, 0, 0, 16383),                 // Feedforward 2nd Gain
    rw(90, 2, false, 0, 0, 16383),                 // Feedforward 1st Gain
    rw(98, 1, false, 0, 0, 127),                   // Bus Watchdog
    rw(100, 2, false, 0, -885, 885),               // Goal PWM
    rw(104, 4, false, 0, -1023, 1023),             // Goal Velocity
    rw(108, 4, false, 0, 0, 32767),                // Profile Acceleration
    rw(112, 4, false, 0, 0, 32767),                // Profile Velocity
    rw(116, 4, false, 2048, -1_048_575, 1_048_575),// Goal Position
    ro(120, 2, false, 0),                          // Realtime Tick
    ro(122, 1, false, 0),                          // Moving
    ro(123, 1, false, 0),                          // Moving Status
    ro(124, 2, false, 0),                          // Present PWM
    ro(126, 2, false, 0),                          // Present Load
    ro(128, 4, false, 0),                          // Present Velocity
    ro(132, 4, false, 2048),                       // Present Position
    ro(136, 4, false, 0),                          // Velocity Trajectory
    ro(140, 4, false, 2048),                       // Position Trajectory
    ro(144, 2, false, 120),                        // Present Input Voltage, 0.1 V
    ro(146, 1, false, 30),                         // Present Temperature, °C
    ro(147, 1, false, 0),                          // Backup Ready
];

fn item_at(address: usize) -> Option<&'static ItemSpec> {
    ITEMS.iter().find(|item| usize::from(item.address) == address)
}

/// What the emulator models: which motors, and their identity.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    pub ids: Vec<u8>,
    pub model_number: u16,
    pub firmware: u8,
    /// Seed of the random fault generator.
    pub seed: u64,
}

impl EmulatorConfig {
    pub fn new(ids: &[u8]) -> Self {
        Self { ids: ids.to_vec(), model_number: ct::MODEL_2XL430_W250, firmware: 46, seed: 0 }
    }
}

/// One emulated motor.
struct Motor {
    table: Vec<u8>,
    /// Shaft position in ticks before Homing Offset.
    shaft_ticks: f64,
    velocity_ticks_s: f64,
    last_update: Instant,
    registered: Option<(u16, Vec<u8>)>,
}

impl Motor {
    fn new(id: u8, model: u16, firmware: u8, now: Instant) -> Self {
        let mut table = vec![0u8; TABLE_LEN];
        for item in ITEMS {
            put(&mut table, item.address, item.size, item.default);
        }
        put(&mut table, ct::MODEL_NUMBER.address, 2, i64::from(model));
        put(&mut table, ct::FIRMWARE_VERSION.address, 1, i64::from(firmware));
        put(&mut table, ct::ID.address, 1, i64::from(id));
        Self { table, shaft_ticks: 2048.0, velocity_ticks_s: 0.0, last_update: now, registered: None }
    }

    fn get(&self, item: ct::Item) -> i64 {
        get(&self.table, item.address, item.size)
    }

    fn set(&mut self, item: ct::Item, value: i64) {
        put(&mut self.table, item.address, item.size, value);
    }

    fn torque_on(&self) -> bool {
        self.get(ct::TORQUE_ENABLE) == 1
    }

    fn hardware_error(&self) -> u8 {
        self.get(ct::HARDWARE_ERROR_STATUS) as u8
    }

    fn present_ticks(&self) -> i64 {
        self.shaft_ticks.round() as i64 + self.get(ct::HOMING_OFFSET)
    }

    /// Move the shaft for the time since the last update and refresh the Present items.
    fn advance(&mut self, now: Instant, start: Instant) {
        let dt = now.saturating_duration_since(self.last_update).as_secs_f64();
        self.last_update = now;
        let mode = self.get(ct::OPERATING_MODE);
        let position_mode =
            mode == ct::OperatingMode::Position as i64 || mode == ct::OperatingMode::ExtendedPosition as i64;
        if self.torque_on() && position_mode {
            let target = (self.get(ct::GOAL_POSITION) - self.get(ct::HOMING_OFFSET)) as f64;
            self.step_towards(target, dt);
        } else {
            self.velocity_ticks_s = 0.0;
        }
        self.refresh_present(now, start);
    }

    /// Trapezoidal profile: speed up to Profile Velocity at Profile Acceleration, brake in time.
    fn step_towards(&mut self, target: f64, dt: f64) {
        let ticks_s_per_unit = ct::VELOCITY_UNIT_RPM / 60.0 * ct::TICKS_PER_REV;
        let profile_velocity = match self.get(ct::PROFILE_VELOCITY) {
            0 => self.get(ct::VELOCITY_LIMIT),
            v => v.min(self.get(ct::VELOCITY_LIMIT)),
        };
        let v_max = profile_velocity as f64 * ticks_s_per_unit;
        let a_max = match self.get(ct::PROFILE_ACCELERATION) {
            0 => f64::INFINITY,
            a => a as f64 * ct::ACCELERATION_UNIT_RPM2 / 3600.0 * ct::TICKS_PER_REV,
        };
        let error = target - self.shaft_ticks;
        let braking_speed = (2.0 * a_max * error.abs()).sqrt();
        let desired = error.signum() * v_max.min(braking_speed);
        // Profile Acceleration 0 means no limit; ∞ · 0 at dt = 0 (two reads within one clock
        // tick) would be a NaN bound for `clamp`, which panics on it.
        self.velocity_ticks_s = if a_max.is_finite() {
            let dv_max = a_max * dt;
            self.velocity_ticks_s + (desired - self.velocity_ticks_s).clamp(-dv_max, dv_max)
        } else {
            desired
        };
        let step = self.velocity_ticks_s * dt;
        if step.abs() >= error.abs() || error == 0.0 {
            self.shaft_ticks = target;
            self.velocity_ticks_s = 0.0;
        } else {
            self.shaft_ticks += step;
        }
    }

    fn refresh_present(&mut self, now: Instant, start: Instant) {
        let units_per_tick_s = 60.0 / (ct::VELOCITY_UNIT_RPM * ct::TICKS_PER_REV);
        let velocity = (self.velocity_ticks_s * units_per_tick_s).round() as i64;
        let present = self.present_ticks();
        self.set(ct::PRESENT_POSITION, present);
        self.set(ct::PRESENT_VELOCITY, velocity);
        put(&mut self.table, 136, 4, velocity);
        put(&mut self.table, 140, 4, present);
        let moving = self.torque_on() && (self.get(ct::GOAL_POSITION) - present).abs() > 0;
        self.set(ct::MOVING, i64::from(moving));
        let tick_ms = now.saturating_duration_since(start).as_millis() % 32768;
        put(&mut self.table, 120, 2, tick_ms as i64);
    }

    /// Validate and apply a write; returns the status error code.
    fn write(&mut self, address: u16, data: &[u8]) -> u8 {
        let code = self.check_write(address, data);
        if code != STATUS_OK {
            return code;
        }
        let mut offset = 0usize;
        while offset < data.len() {
            let item = item_at(usize::from(address) + offset).expect("checked by check_write");
            let size = usize::from(item.size);
            self.apply(item, &data[offset..offset + size]);
            offset += size;
        }
        STATUS_OK
    }

    fn check_write(&self, address: u16, data: &[u8]) -> u8 {
        let mut offset = 0usize;
        while offset < data.len() {
            let Some(item) = item_at(usize::from(address) + offset) else { return ERR_ACCESS };
            let size = usize::from(item.size);
            if item.access == Access::Read {
                return ERR_ACCESS;
            }
            if offset + size > data.len() {
                return ERR_DATA_LENGTH;
            }
            if item.eeprom && self.torque_on() {
                return ERR_ACCESS;
            }
            let value = decode_signed(&data[offset..offset + size], item.range.0 < 0);
            if value < item.range.0 || value > item.range.1 {
                return ERR_DATA_RANGE;
            }
            if item.address == ct::GOAL_POSITION.address && !self.goal_within_limits(value) {
                return ERR_DATA_LIMIT;
            }
            offset += size;
        }
        STATUS_OK
    }

    fn goal_within_limits(&self, goal: i64) -> bool {
        if self.get(ct::OPERATING_MODE) != ct::OperatingMode::Position as i64 {
            return true;
        }
        (self.get(ct::MIN_POSITION_LIMIT)..=self.get(ct::MAX_POSITION_LIMIT)).contains(&goal)
    }

    fn apply(&mut self, item: &ItemSpec, bytes: &[u8]) {
        let value = decode_signed(bytes, item.range.0 < 0);
        if item.address == ct::TORQUE_ENABLE.address {
            // A latched hardware error keeps torque off until reboot.
            let enable = value == 1 && self.hardware_error() == 0;
            if enable && !self.torque_on() {
                self.velocity_ticks_s = 0.0;
            }
            self.set(ct::TORQUE_ENABLE, i64::from(enable));
            return;
        }
        put(&mut self.table, item.address, item.size, value);
    }

    fn read(&self, address: u16, length: u16) -> Result<Vec<u8>, u8> {
        let start = usize::from(address);
        let end = start + usize::from(length);
        if length == 0 || end > TABLE_LEN {
            return Err(ERR_ACCESS);
        }
        Ok(self.table[start..end].to_vec())
    }

    /// Reboot: RAM items back to their defaults, hardware error cleared, torque off.
    fn reboot(&mut self) {
        for item in ITEMS.iter().filter(|item| !item.eeprom) {
            put(&mut self.table, item.address, item.size, item.default);
        }
        let present = self.present_ticks();
        self.set(ct::GOAL_POSITION, present);
        self.velocity_ticks_s = 0.0;
        self.registered = None;
    }

    fn factory_reset(&mut self, keep_id: bool, keep_baud: bool) {
        let (id, baud) = (self.get(ct::ID), self.get(ct::BAUD_RATE));
        for item in ITEMS.iter().filter(|item| item.access == Access::ReadWrite) {
            put(&mut self.table, item.address, item.size, item.default);
        }
        self.set(ct::ID, if keep_id { id } else { 1 });
        self.set(ct::BAUD_RATE, if keep_baud { baud } else { 1 });
        self.reboot();
    }

    fn raise_hardware_error(&mut self, bits: u8) {
        let latched = self.hardware_error() | bits;
        self.set(ct::HARDWARE_ERROR_STATUS, i64::from(latched));
        if latched & self.get(ct::SHUTDOWN) as u8 != 0 {
            self.set(ct::TORQUE_ENABLE, 0);
            self.velocity_ticks_s = 0.0;
        }
        if bits & HardwareErrorBits::OVERHEATING != 0 {
            let limit = self.get(ct::TEMPERATURE_LIMIT);
            self.set(ct::PRESENT_TEMPERATURE, limit + 3);
        }
        if bits & HardwareErrorBits::INPUT_VOLTAGE != 0 {
            self.set(ct::PRESENT_INPUT_VOLTAGE, 50);
        }
    }

    fn status_error(&self, code: u8) -> u8 {
        if self.hardware_error() != 0 { code | ALERT } else { code }
    }
}

fn get(table: &[u8], address: u16, size: u16) -> i64 {
    let bytes = &table[usize::from(address)..usize::from(address + size)];
    decode_signed(bytes, size > 1)
}

fn put(table: &mut [u8], address: u16, size: u16, value: i64) {
    let bytes = value.to_le_bytes();
    table[usize::from(address)..usize::from(address + size)].copy_from_slice(&bytes[..usize::from(size)]);
}

fn decode_signed(bytes: &[u8], signed: bool) -> i64 {
    match (bytes.len(), signed) {
        (1, _) => i64::from(bytes[0]),
        (2, true) => i64::from(i16::from_le_bytes([bytes[0], bytes[1]])),
        (2, false) => i64::from(u16::from_le_bytes([bytes[0], bytes[1]])),
        (4, true) => i64::from(i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
        (4, false) => i64::from(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
        _ => 0,
    }
}

/// Random faults, drawn per status packet from a seeded generator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomFaults {
    pub drop_probability: f64,
    pub corrupt_probability: f64,
}

#[derive(Debug)]
struct FaultState {
    drop_next: u32,
    corrupt_next: u32,
    delay: Duration,
    random: Option<RandomFaults>,
    rng: ChaCha8Rng,
    silent: BTreeSet<u8>,
}

/// What happens to one status packet on its way out.
enum Fate {
    Send { corrupt: bool },
    Drop,
}

impl FaultState {
    fn fate(&mut self) -> Fate {
        if self.drop_next > 0 {
            self.drop_next -= 1;
            return Fate::Drop;
        }
        if self.corrupt_next > 0 {
            self.corrupt_next -= 1;
            return Fate::Send { corrupt: true };
        }
        if let Some(random) = self.random {
            if self.rng.random_bool(random.drop_probability) {
                return Fate::Drop;
            }
            return Fate::Send { corrupt: self.rng.random_bool(random.corrupt_probability) };
        }
        Fate::Send { corrupt: false }
    }
}

struct State {
    motors: BTreeMap<u8, Motor>,
    faults: FaultState,
    start: Instant,
}

impl State {
    fn advance_all(&mut self, now: Instant) {
        let start = self.start;
        for motor in self.motors.values_mut() {
            motor.advance(now, start);
        }
    }
}

struct Shared {
    state: Mutex<State>,
    stop: AtomicBool,
    instructions: AtomicU64,
    bytes_received: AtomicU64,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic in the serving thread must not make every later inspection panic too.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// The state of one emulated motor, for tests and the CLI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorSnapshot {
    pub id: u8,
    pub torque_enabled: bool,
    pub goal_ticks: i32,
    pub present_ticks: i32,
    pub profile_velocity: i32,
    pub hardware_error: HardwareErrorBits,
}

/// A running emulator. Dropping it stops the thread and closes the pty.
pub struct Emulator {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    device_path: PathBuf,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator").field("device_path", &self.device_path).finish_non_exhaustive()
    }
}

impl Emulator {
    /// Emulate motors with `ids` (2XL430-W250, firmware 46) on a new pty.
    pub fn spawn(ids: &[u8]) -> io::Result<Self> {
        Self::with_config(EmulatorConfig::new(ids))
    }

    pub fn with_config(config: EmulatorConfig) -> io::Result<Self> {
        validate_ids(&config.ids)?;
        let (mut master, slave) = SerialPort::pair()?;
        master.set_read_timeout(Duration::from_millis(5))?;
        master.set_write_timeout(Duration::from_millis(500))?;
        let device_path = slave_path(&slave)?;
        let now = Instant::now();
        let motors =
            config.ids.iter().map(|&id| (id, Motor::new(id, config.model_number, config.firmware, now))).collect();
        let faults = FaultState {
            drop_next: 0,
            corrupt_next: 0,
            delay: Duration::ZERO,
            random: None,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            silent: BTreeSet::new(),
        };
        let shared = Arc::new(Shared {
            state: Mutex::new(State { motors, faults, start: now }),
            stop: AtomicBool::new(false),
            instructions: AtomicU64::new(0),
            bytes_received: AtomicU64::new(0),
        });
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("dxl-emulator".into())
            .spawn(move || serve(&thread_shared, master, slave))?;
        Ok(Self { shared, thread: Some(thread), device_path })
    }

    /// The path to open, e.g. `/dev/pts/7`.
    pub fn device_path(&self) -> &Path {
        &self.device_path
    }

    pub fn faults(&self) -> FaultInjector {
        FaultInjector { shared: Arc::clone(&self.shared) }
    }

    /// Valid instruction packets received so far (any ID).
    pub fn instructions_received(&self) -> u64 {
        self.shared.instructions.load(Ordering::SeqCst)
    }

    /// Bytes received so far, valid or not.
    pub fn bytes_received(&self) -> u64 {
        self.shared.bytes_received.load(Ordering::SeqCst)
    }

    pub fn motor(&self, id: u8) -> Option<MotorSnapshot> {
        let mut state = self.shared.lock();
        state.advance_all(Instant::now());
        state.motors.get(&id).map(|motor| MotorSnapshot {
            id,
            torque_enabled: motor.torque_on(),
            goal_ticks: motor.get(ct::GOAL_POSITION) as i32,
            present_ticks: motor.present_ticks() as i32,
            profile_velocity: motor.get(ct::PROFILE_VELOCITY) as i32,
            hardware_error: HardwareErrorBits(motor.hardware_error()),
        })
    }

    /// Turn the shaft of motor `id` to `ticks` as a hand would with torque off (with torque on
    /// the motor pulls back towards its goal).
    pub fn set_position(&self, id: u8, ticks: i32) {
        let mut state = self.shared.lock();
        let now = Instant::now();
        let start = state.start;
        if let Some(motor) = state.motors.get_mut(&id) {
            motor.shaft_ticks = f64::from(ticks) - motor.get(ct::HOMING_OFFSET) as f64;
            motor.refresh_present(now, start);
        }
    }

    /// Pull the plug: stop serving and close both ends of the pty held here. A host that has
    /// the device open sees a hang-up (EIO) on its next read or write.
    pub fn unplug(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }

    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|thread| !thread.is_finished())
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.unplug();
    }
}

/// Injects faults into a running emulator; cheap to clone and `Send`.
#[derive(Clone)]
pub struct FaultInjector {
    shared: Arc<Shared>,
}

impl FaultInjector {
    /// Swallow the next `n` status packets.
    pub fn drop_replies(&self, n: u32) {
        self.shared.lock().faults.drop_next = n;
    }

    /// Flip a bit of the CRC of the next `n` status packets.
    pub fn corrupt_replies(&self, n: u32) {
        self.shared.lock().faults.corrupt_next = n;
    }

    /// Wait `delay` (on top of Return Delay Time) before every status packet.
    pub fn delay_replies(&self, delay: Duration) {
        self.shared.lock().faults.delay = delay;
    }

    /// Drop or corrupt (a random bit of a random byte) each status packet at random.
    pub fn random(&self, faults: Option<RandomFaults>) {
        self.shared.lock().faults.random = faults;
    }

    /// Motor `id` stops answering (and executing) anything.
    pub fn silence(&self, id: u8) {
        self.shared.lock().faults.silent.insert(id);
    }

    pub fn revive(&self, id: u8) {
        self.shared.lock().faults.silent.remove(&id);
    }

    /// Latch hardware error `bits` (`HardwareErrorBits::OVERLOAD` …) in motor `id`, with the
    /// firmware's reaction: torque off if the bit is in Shutdown, alert bit in every status.
    pub fn hardware_error(&self, id: u8, bits: u8) {
        let mut state = self.shared.lock();
        let now = Instant::now();
        state.advance_all(now);
        if let Some(motor) = state.motors.get_mut(&id) {
            motor.raise_hardware_error(bits);
        }
    }

    /// Remove every injected fault except latched hardware errors (those need a reboot).
    pub fn clear(&self) {
        let mut state = self.shared.lock();
        let faults = &mut state.faults;
        faults.drop_next = 0;
        faults.corrupt_next = 0;
        faults.delay = Duration::ZERO;
        faults.random = None;
        faults.silent.clear();
    }
}

fn validate_ids(ids: &[u8]) -> io::Result<()> {
    let invalid = |message: String| io::Error::new(io::ErrorKind::InvalidInput, message);
    if ids.is_empty() {
        return Err(invalid("the emulator needs at least one motor ID".into()));
    }
    let mut seen = BTreeSet::new();
    for &id in ids {
        if id > crate::protocol::MAX_MOTOR_ID {
            return Err(invalid(format!("motor ID {id} is out of range 0..=252")));
        }
        if !seen.insert(id) {
            return Err(invalid(format!("motor ID {id} is listed twice")));
        }
    }
    Ok(())
}

/// The slave end's device path, from the file descriptor the pty pair opened.
fn slave_path(slave: &SerialPort) -> io::Result<PathBuf> {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::io::AsRawFd;
        std::fs::read_link(format!("/proc/self/fd/{}", slave.as_raw_fd()))
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = slave;
        Err(io::Error::new(io::ErrorKind::Unsupported, "the emulator's pty path is only available on Linux"))
    }
}

/// The emulator thread: read instructions, answer them, until stopped. `_slave` stays open so
/// that the master does not see a hang-up while no host has the device open.
fn serve(shared: &Shared, master: SerialPort, _slave: SerialPort) {
    let mut decoder = Decoder::new();
    let mut buffer = [0u8; 1024];
    while !shared.stop.load(Ordering::SeqCst) {
        match master.read(&mut buffer) {
            Ok(n) => {
                shared.bytes_received.fetch_add(n as u64, Ordering::SeqCst);
                decoder.push(&buffer[..n]);
            }
            Err(e) if e.kind() == io::ErrorKind::TimedOut => continue,
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
        while let Some(decoded) = decoder.next_packet() {
            let replies = match decoded {
                Ok(packet) if packet.is_status() => continue,
                Ok(packet) => {
                    shared.instructions.fetch_add(1, Ordering::SeqCst);
                    handle(&mut shared.lock(), &packet)
                }
                Err(FrameError::Crc { id, .. }) => crc_error_reply(&mut shared.lock(), id),
                Err(FrameError::Length { .. }) => Vec::new(),
            };
            send_replies(shared, &master, replies);
        }
    }
}

/// A status packet to send, after `delay`.
struct Outgoing {
    packet: Packet,
    delay: Duration,
}

fn send_replies(shared: &Shared, master: &SerialPort, replies: Vec<Outgoing>) {
    for reply in replies {
        let (fate, extra_delay, corrupt_at) = {
            let mut state = shared.lock();
            let fate = state.faults.fate();
            let random_position = state.faults.random.is_some();
            let at = if random_position { Some(state.faults.rng.random_range(0..64usize)) } else { None };
            (fate, state.faults.delay, at)
        };
        std::thread::sleep(reply.delay + extra_delay);
        let mut bytes = reply.packet.encode();
        match fate {
            Fate::Drop => continue,
            Fate::Send { corrupt: true } => {
                let index = corrupt_at.map_or(bytes.len() - 1, |at| at % bytes.len());
                bytes[index] ^= 1 << (index % 8);
            }
            Fate::Send { corrupt: false } => {}
        }
        if master.write_all(&bytes).is_err() {
            return;
        }
    }
}

fn crc_error_reply(state: &mut State, id: u8) -> Vec<Outgoing> {
    if state.faults.silent.contains(&id) {
        return Vec::new();
    }
    match state.motors.get(&id) {
        Some(motor) if motor.get(ct::STATUS_RETURN_LEVEL) == 2 => {
            vec![reply(motor, id, ERR_CRC, &[])]
        }
        _ => Vec::new(),
    }
}

fn reply(motor: &Motor, id: u8, code: u8, params: &[u8]) -> Outgoing {
    let delay = Duration::from_micros(2 * motor.get(ct::RETURN_DELAY_TIME) as u64);
    Outgoing { packet: Packet::status(id, motor.status_error(code), params), delay }
}

/// Whether a motor answers an instruction, by its Status Return Level (0: ping only, 1: ping
/// and reads, 2: everything).
fn answers(motor: &Motor, inst: u8) -> bool {
    match motor.get(ct::STATUS_RETURN_LEVEL) {
        0 => inst == instruction::PING,
        1 => matches!(inst, instruction::PING | instruction::READ | instruction::SYNC_READ | instruction::BULK_READ),
        _ => true,
    }
}

fn handle(state: &mut State, packet: &Packet) -> Vec<Outgoing> {
    state.advance_all(Instant::now());
    let targets: Vec<u8> =
        if packet.id == BROADCAST_ID { state.motors.keys().copied().collect() } else { vec![packet.id] };
    let silent = state.faults.silent.clone();
    match packet.instruction {
        instruction::SYNC_READ => sync_read(state, &packet.payload, &silent),
        instruction::SYNC_WRITE => {
            sync_write(state, &packet.payload, &silent);
            Vec::new()
        }
        instruction::BULK_READ => bulk_read(state, &packet.payload, &silent),
        instruction::BULK_WRITE => {
            bulk_write(state, &packet.payload, &silent);
            Vec::new()
        }
        _ => {
            let mut out = Vec::new();
            for id in targets.into_iter().filter(|id| !silent.contains(id)) {
                let Some(motor) = state.motors.get_mut(&id) else { continue };
                let (code, params) = unicast(motor, packet);
                let is_broadcast = packet.id == BROADCAST_ID;
                let answer =
                    answers(motor, packet.instruction) && (!is_broadcast || packet.instruction == instruction::PING);
                if answer {
                    out.push(reply(motor, id, code, &params));
                }
                if packet.instruction == instruction::REBOOT && code == STATUS_OK {
                    motor.reboot();
                }
            }
            out
        }
    }
}

/// Execute a single-motor instruction: (status error code, parameters).
fn unicast(motor: &mut Motor, packet: &Packet) -> (u8, Vec<u8>) {
    let p = &packet.payload;
    match packet.instruction {
        instruction::PING => {
            let model = (motor.get(ct::MODEL_NUMBER) as u16).to_le_bytes();
            (STATUS_OK, vec![model[0], model[1], motor.get(ct::FIRMWARE_VERSION) as u8])
        }
        instruction::READ if p.len() == 4 => {
            match motor.read(u16::from_le_bytes([p[0], p[1]]), u16::from_le_bytes([p[2], p[3]])) {
                Ok(data) => (STATUS_OK, data),
                Err(code) => (code, Vec::new()),
            }
        }
        instruction::WRITE if p.len() > 2 => (motor.write(u16::from_le_bytes([p[0], p[1]]), &p[2..]), Vec::new()),
        instruction::REG_WRITE if p.len() > 2 => {
            let address = u16::from_le_bytes([p[0], p[1]]);
            let code = motor.check_write(address, &p[2..]);
            if code == STATUS_OK {
                motor.registered = Some((address, p[2..].to_vec()));
                motor.table[69] = 1;
            }
            (code, Vec::new())
        }
        instruction::ACTION => match motor.registered.take() {
            Some((address, data)) => {
                motor.table[69] = 0;
                (motor.write(address, &data), Vec::new())
            }
            None => (ERR_INSTRUCTION, Vec::new()),
        },
        instruction::REBOOT => (STATUS_OK, Vec::new()),
        instruction::FACTORY_RESET if p.len() == 1 => factory_reset(motor, packet.id == BROADCAST_ID, p[0]),
        instruction::READ | instruction::WRITE | instruction::REG_WRITE | instruction::FACTORY_RESET => {
            (ERR_DATA_LENGTH, Vec::new())
        }
        _ => (ERR_INSTRUCTION, Vec::new()),
    }
}

fn factory_reset(motor: &mut Motor, broadcast: bool, kind: u8) -> (u8, Vec<u8>) {
    match kind {
        // Firmware 42+ ignores a broadcast reset-all, which would give every motor ID 1.
        0xFF if broadcast => (ERR_RESULT_FAIL, Vec::new()),
        0xFF => {
            motor.factory_reset(false, false);
            (STATUS_OK, Vec::new())
        }
        0x01 => {
            motor.factory_reset(true, false);
            (STATUS_OK, Vec::new())
        }
        0x02 => {
            motor.factory_reset(true, true);
            (STATUS_OK, Vec::new())
        }
        _ => (ERR_DATA_RANGE, Vec::new()),
    }
}

fn sync_read(state: &mut State, p: &[u8], silent: &BTreeSet<u8>) -> Vec<Outgoing> {
    if p.len() < 5 {
        return Vec::new();
    }
    let address = u16::from_le_bytes([p[0], p[1]]);
    let length = u16::from_le_bytes([p[2], p[3]]);
    let mut out = Vec::new();
    for id in p[4..].iter().copied().filter(|id| !silent.contains(id)) {
        let Some(motor) = state.motors.get(&id) else { continue };
        if !answers(motor, instruction::SYNC_READ) {
            continue;
        }
        out.push(match motor.read(address, length) {
            Ok(data) => reply(motor, id, STATUS_OK, &data),
            Err(code) => reply(motor, id, code, &[]),
        });
    }
    out
}

fn sync_write(state: &mut State, p: &[u8], silent: &BTreeSet<u8>) {
    if p.len() < 4 {
        return;
    }
    let address = u16::from_le_bytes([p[0], p[1]]);
    let length = usize::from(u16::from_le_bytes([p[2], p[3]]));
    for chunk in p[4..].chunks_exact(length + 1) {
        if silent.contains(&chunk[0]) {
            continue;
        }
        if let Some(motor) = state.motors.get_mut(&chunk[0]) {
            motor.write(address, &chunk[1..]);
        }
    }
}

fn bulk_read(state: &mut State, p: &[u8], silent: &BTreeSet<u8>) -> Vec<Outgoing> {
    let mut out = Vec::new();
    for entry in p.chunks_exact(5) {
        let id = entry[0];
        let address = u16::from_le_bytes([entry[1], entry[2]]);
        let length = u16::from_le_bytes([entry[3], entry[4]]);
        let Some(motor) = state.motors.get(&id) else { continue };
        if silent.contains(&id) || !answers(motor, instruction::BULK_READ) {
            continue;
        }
        out.push(match motor.read(address, length) {
            Ok(data) => reply(motor, id, STATUS_OK, &data),
            Err(code) => reply(motor, id, code, &[]),
        });
    }
    out
}

fn bulk_write(state: &mut State, p: &[u8], silent: &BTreeSet<u8>) {
    let mut rest = p;
    while rest.len() >= 5 {
        let id = rest[0];
        let address = u16::from_le_bytes([rest[1], rest[2]]);
        let length = usize::from(u16::from_le_bytes([rest[3], rest[4]]));
        let Some(data) = rest.get(5..5 + length) else { return };
        if let Some(motor) = state.motors.get_mut(&id).filter(|_| !silent.contains(&id)) {
            motor.write(address, data);
        }
        rest = &rest[5 + length..];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motor() -> Motor {
        Motor::new(1, ct::MODEL_2XL430_W250, 46, Instant::now())
    }

    #[test]
    fn defaults_are_the_e_manual_values() {
        let m = motor();
        assert_eq!(m.get(ct::MODEL_NUMBER), 1090);
        assert_eq!(m.get(ct::RETURN_DELAY_TIME), 250);
        assert_eq!(m.get(ct::OPERATING_MODE), 3);
        assert_eq!(m.get(ct::VELOCITY_LIMIT), 265);
        assert_eq!(m.get(ct::SHUTDOWN), 52);
        assert_eq!(m.get(ct::PRESENT_POSITION), 2048);
    }

    #[test]
    fn writes_are_checked_like_the_firmware() {
        let mut m = motor();
        assert_eq!(m.write(132, &[0, 0, 0, 0]), ERR_ACCESS, "read-only");
        assert_eq!(m.write(14, &[0]), ERR_ACCESS, "undefined address");
        assert_eq!(m.write(116, &[0, 8]), ERR_DATA_LENGTH, "half an item");
        assert_eq!(m.write(64, &[2]), ERR_DATA_RANGE);
        assert_eq!(m.write(116, &5000i32.to_le_bytes()), ERR_DATA_LIMIT, "beyond Max Position Limit");
        assert_eq!(m.write(64, &[1]), STATUS_OK);
        assert_eq!(m.write(11, &[4]), ERR_ACCESS, "EEPROM is locked while torque is on");
        // Profile Acceleration, Profile Velocity and Goal Position in one write.
        let mut data = 0i32.to_le_bytes().to_vec();
        data.extend(100i32.to_le_bytes());
        data.extend(3000i32.to_le_bytes());
        assert_eq!(m.write(108, &data), STATUS_OK);
        assert_eq!(m.get(ct::GOAL_POSITION), 3000);
    }

    /// A motor whose clock starts at the returned instant, with the profile items written
    /// (address, value), torque on and a goal position set.
    fn moving_to(goal: i32, profile: &[(u16, i32)]) -> (Motor, Instant) {
        let mut m = motor();
        let t0 = Instant::now();
        m.last_update = t0;
        for &(address, value) in profile {
            m.write(address, &value.to_le_bytes());
        }
        m.write(64, &[1]);
        m.write(116, &goal.to_le_bytes());
        (m, t0)
    }

    #[test]
    fn moves_at_profile_velocity() {
        let (mut m, t0) = moving_to(3048, &[(112, 100)]);
        // 100 units = 22.9 rev/min = 1563.3 ticks/s.
        m.advance(t0 + Duration::from_millis(200), t0);
        let expected = 2048.0 + 0.2 * 100.0 * 0.229 / 60.0 * 4096.0;
        assert!((m.shaft_ticks - expected).abs() < 1.0, "{} vs {expected}", m.shaft_ticks);
        m.advance(t0 + Duration::from_secs(2), t0);
        assert_eq!(m.get(ct::PRESENT_POSITION), 3048);
        assert_eq!(m.get(ct::MOVING), 0);
    }

    #[test]
    fn two_updates_at_one_instant_without_an_acceleration_limit_hold_the_shaft() {
        let (mut m, t0) = moving_to(3048, &[(108, 0)]);
        m.advance(t0, t0);
        assert_eq!(m.shaft_ticks, 2048.0);
        m.advance(t0 + Duration::from_millis(100), t0);
        assert!(m.shaft_ticks > 2048.0 && m.shaft_ticks.is_finite(), "{}", m.shaft_ticks);
    }

    #[test]
    fn acceleration_limits_the_start() {
        let (mut m, t0) = moving_to(4000, &[(108, 10), (112, 200)]);
        let mut t = t0;
        for _ in 0..10 {
            t += Duration::from_millis(10);
            m.advance(t, t0);
        }
        // s = a t² / 2 with a = 10 × 214.577 rev/min² in ticks/s².
        let a = 10.0 * 214.577 / 3600.0 * 4096.0;
        let expected = 2048.0 + 0.5 * a * 0.1f64.powi(2);
        assert!((m.shaft_ticks - expected).abs() < 0.1 * (expected - 2048.0), "{} vs {expected}", m.shaft_ticks);
    }

    #[test]
    fn overload_turns_torque_off_until_reboot() {
        let mut m = motor();
        m.write(64, &[1]);
        m.raise_hardware_error(HardwareErrorBits::OVERLOAD);
        assert!(!m.torque_on());
        assert_eq!(m.status_error(0), ALERT);
        m.write(64, &[1]);
        assert!(!m.torque_on(), "torque stays off while the error is latched");
        m.reboot();
        assert_eq!(m.hardware_error(), 0);
        m.write(64, &[1]);
        assert!(m.torque_on());
    }

    #[test]
    fn duplicate_ids_are_refused() {
        assert!(Emulator::spawn(&[1, 2, 2]).is_err());
        assert!(Emulator::spawn(&[]).is_err());
        assert!(Emulator::spawn(&[253]).is_err());
    }
}
