//! A Dynamixel Protocol 2.0 bus master over a serial port (ROBOTIS e-manual, "DYNAMIXEL
//! Protocol 2.0": Ping, Read, Write, Sync Read, Sync Write, Reboot, Factory Reset).
//!
//! Instruction packets go out through the `dynamixel2` crate's [`dynamixel2::Bus`] (framing,
//! stuffing, CRC, discarding stale input). Status packets come back through this crate's
//! [`crate::protocol::Decoder`], which reports a corrupted length as an error instead of
//! panicking and lets every reply have its own deadline (see [`crate::protocol`] for why).
//!
//! Every reply must arrive within the configured timeout plus the time its bytes and the
//! instruction's take on the wire at the bus's baud rate; otherwise [`DxlError::Timeout`].

use crate::control_table::HardwareErrorBits;
use crate::protocol::{self, BROADCAST_ID, Decoder, FrameError, MAX_MOTOR_ID, Packet, instruction};
use dynamixel2::instructions::SyncWriteData;
use serial2::SerialPort;
use std::collections::BTreeSet;
use std::fmt;
use std::io;
use std::path::Path;
use std::time::{Duration, Instant};
use thiserror::Error;

/// How long one blocking read of the serial port waits before the deadline is checked again.
const POLL_SLICE: Duration = Duration::from_millis(1);
/// Largest parameter block an instruction may carry (the write buffer holds it stuffed).
pub const MAX_PARAMETERS: usize = 512;
const WRITE_BUFFER_LEN: usize = 1024;

/// The error field of a status packet (e-manual, "Status Packet": Error).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusError {
    ResultFail,
    Instruction,
    Crc,
    DataRange,
    DataLength,
    DataLimit,
    Access,
    Other(u8),
}

impl StatusError {
    pub fn from_code(code: u8) -> Self {
        match code {
            1 => Self::ResultFail,
            2 => Self::Instruction,
            3 => Self::Crc,
            4 => Self::DataRange,
            5 => Self::DataLength,
            6 => Self::DataLimit,
            7 => Self::Access,
            other => Self::Other(other),
        }
    }

    pub fn code(self) -> u8 {
        match self {
            Self::ResultFail => 1,
            Self::Instruction => 2,
            Self::Crc => 3,
            Self::DataRange => 4,
            Self::DataLength => 5,
            Self::DataLimit => 6,
            Self::Access => 7,
            Self::Other(code) => code,
        }
    }
}

impl fmt::Display for StatusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Self::ResultFail => "result fail (the instruction could not be processed)",
            Self::Instruction => "instruction error (undefined instruction, or Action without Reg Write)",
            Self::Crc => "CRC error (the motor received a corrupted instruction)",
            Self::DataRange => "data range error (value outside the item's range)",
            Self::DataLength => "data length error (write shorter than the item)",
            Self::DataLimit => "data limit error (value outside the configured limit)",
            Self::Access => "access error (read-only or undefined address, or EEPROM locked by torque)",
            Self::Other(code) => return write!(f, "unknown error {code:#04x}"),
        };
        write!(f, "{text} [{:#04x}]", self.code())
    }
}

/// Why a bus transaction failed.
#[derive(Debug, Error)]
pub enum DxlError {
    // The causes are part of the message (not `#[source]`), so that a one-line report says it all.
    #[error("cannot open serial port {port}: {error}")]
    Open { port: String, error: io::Error },
    #[error("{port}: motor {id} sent no status packet within {timeout:?}")]
    Timeout { port: String, id: u8, timeout: Duration },
    #[error("{port}: {frame}")]
    Crc { port: String, frame: FrameError },
    #[error("{port}: malformed status packet: {frame}")]
    Malformed { port: String, frame: FrameError },
    #[error("{port}: motor {id} reports {error}")]
    Status { port: String, id: u8, error: StatusError },
    #[error("{port}: motor {id} reports a hardware error: {bits}")]
    Hardware { port: String, id: u8, bits: HardwareErrorBits },
    #[error("{port}: expected a status packet from motor {expected}, got one from motor {actual}")]
    UnexpectedId { port: String, expected: u8, actual: u8 },
    #[error("{port}: motor {id} returned {actual} data bytes, expected {expected}")]
    UnexpectedLength { port: String, id: u8, expected: usize, actual: usize },
    #[error("{port}: the serial port is gone (unplugged?): {error}")]
    Disconnected { port: String, error: io::Error },
    #[error("{port}: serial I/O failed: {error}")]
    Io { port: String, error: io::Error },
    #[error("invalid request, nothing sent: {0}")]
    InvalidRequest(String),
    #[error(
        "{port}: baud rate {baud} is too slow: expected at least {MIN_BAUD} baud, the slowest rate a Dynamixel motor takes"
    )]
    BadBaud { port: String, baud: u32 },
    #[error(
        "refusing to factory-reset motor {id}: it would reset its ID and baud rate and lose the gripper's calibration; use ROBOTIS's Dynamixel Wizard if you really mean it"
    )]
    FactoryResetRefused { id: u8 },
}

/// A motor's answer: its ID, the alert bit (a hardware error is latched) and the data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub id: u8,
    pub alert: bool,
    pub data: Vec<u8>,
}

/// A motor that answered a ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingInfo {
    pub id: u8,
    pub model: u16,
    pub firmware: u8,
    pub alert: bool,
}

/// The slowest baud rate of the Dynamixel X series (its Baud Rate item's value 0).
pub const MIN_BAUD: u32 = 9_600;

/// The bus master.
pub struct DxlBus {
    bus: dynamixel2::Bus<Vec<u8>, Vec<u8>>,
    decoder: Decoder,
    timeout: Duration,
    port_name: String,
    read_chunk: Vec<u8>,
    /// A transaction failed, so late status packets of it may still be on their way.
    dirty: bool,
}

impl fmt::Debug for DxlBus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DxlBus").field("port", &self.port_name).field("timeout", &self.timeout).finish_non_exhaustive()
    }
}

impl DxlBus {
    /// Open `path` at `baud` (8N1, raw). `timeout` is how long to wait for each status packet
    /// beyond its transfer time.
    pub fn open(path: impl AsRef<Path>, baud: u32, timeout: Duration) -> Result<Self, DxlError> {
        let path = path.as_ref();
        let port_name = path.display().to_string();
        if baud < MIN_BAUD {
            // Below it the packet transfer times, which the reply timeouts add, run to hours.
            return Err(DxlError::BadBaud { port: port_name, baud });
        }
        let open_error = |error| DxlError::Open { port: port_name.clone(), error };
        if !path.exists() {
            return Err(open_error(io::Error::new(
                io::ErrorKind::NotFound,
                "no such file or device (is the adapter plugged in?)",
            )));
        }
        let port = SerialPort::open(path, baud).map_err(open_error)?;
        Self::from_port(port, &port_name, timeout)
    }

    /// Use an already configured port (raw mode, 8N1), e.g. one end of `SerialPort::pair()`.
    pub fn from_port(mut port: SerialPort, port_name: &str, timeout: Duration) -> Result<Self, DxlError> {
        let open_error = |error| DxlError::Open { port: port_name.to_owned(), error };
        port.set_read_timeout(POLL_SLICE).map_err(open_error)?;
        port.set_write_timeout(Duration::from_millis(200)).map_err(open_error)?;
        let bus = dynamixel2::Bus::with_buffers(port, vec![0; 16], vec![0; WRITE_BUFFER_LEN])
            .map_err(|e| open_error(io::Error::other(e.to_string())))?;
        Ok(Self {
            bus,
            decoder: Decoder::new(),
            timeout,
            port_name: port_name.to_owned(),
            read_chunk: vec![0; 512],
            dirty: false,
        })
    }

    pub fn port_name(&self) -> &str {
        &self.port_name
    }

    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    pub fn baud_rate(&self) -> u32 {
        self.bus.baud_rate()
    }

    /// Ping one motor: its model number and firmware version.
    pub fn ping(&mut self, id: u8) -> Result<PingInfo, DxlError> {
        check_unicast_id(id)?;
        self.send(id, instruction::PING, &[])?;
        let reply = self.receive_reply(id, 3, 14, &[])?;
        Ok(ping_info(&reply))
    }

    /// Broadcast ping: every motor on the bus, in the order they answer (ascending ID).
    /// Garbled answers are skipped; an I/O failure is an error.
    pub fn scan(&mut self) -> Result<Vec<PingInfo>, DxlError> {
        self.send(BROADCAST_ID, instruction::PING, &[])?;
        let deadline = Instant::now() + self.timeout + self.transfer_time(14 * 253 + 10);
        let mut found = Vec::new();
        loop {
            match self.receive(None, &[], deadline) {
                Ok(packet) if packet.status_params().len() == 3 => found.push(ping_info(&reply_of(packet))),
                Ok(_) | Err(DxlError::Crc { .. } | DxlError::Malformed { .. }) => {}
                Err(DxlError::Timeout { .. }) => break,
                Err(other) => return Err(other),
            }
        }
        found.sort_by_key(|info| info.id);
        found.dedup_by_key(|info| info.id);
        Ok(found)
    }

    /// Read `length` bytes from `address` of motor `id`.
    pub fn read(&mut self, id: u8, address: u16, length: u16) -> Result<Reply, DxlError> {
        check_unicast_id(id)?;
        check_length(usize::from(length))?;
        let mut params = address.to_le_bytes().to_vec();
        params.extend_from_slice(&length.to_le_bytes());
        self.send(id, instruction::READ, &params)?;
        self.receive_reply(id, usize::from(length), 14, &[])
    }

    /// Write `data` at `address` of motor `id`. With the broadcast ID nobody answers and the
    /// returned reply is empty.
    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<Reply, DxlError> {
        if id != BROADCAST_ID {
            check_unicast_id(id)?;
        }
        check_length(data.len() + 2)?;
        let mut params = address.to_le_bytes().to_vec();
        params.extend_from_slice(data);
        self.send(id, instruction::WRITE, &params)?;
        if id == BROADCAST_ID {
            return Ok(Reply { id, alert: false, data: Vec::new() });
        }
        self.receive_reply(id, 0, 12 + params.len(), &[])
    }

    /// Sync Read: the same `length` bytes at `address` from every motor in `ids`, one
    /// instruction, one status packet per motor in the order of `ids`.
    pub fn sync_read(&mut self, ids: &[u8], address: u16, length: u16) -> Result<Vec<Reply>, DxlError> {
        check_id_set(ids)?;
        check_length(usize::from(length) * ids.len())?;
        let mut params = address.to_le_bytes().to_vec();
        params.extend_from_slice(&length.to_le_bytes());
        params.extend_from_slice(ids);
        self.send(BROADCAST_ID, instruction::SYNC_READ, &params)?;
        let mut replies = Vec::with_capacity(ids.len());
        let instruction_bytes = 10 + params.len();
        for (i, &id) in ids.iter().enumerate() {
            let sent_before = if i == 0 { instruction_bytes } else { 0 };
            match self.receive_reply(id, usize::from(length), sent_before, &ids[i + 1..]) {
                Ok(reply) => replies.push(reply),
                // A later motor answered first: this one's status packet never came.
                Err(DxlError::UnexpectedId { actual, .. }) if ids[i + 1..].contains(&actual) => {
                    return Err(DxlError::Timeout { port: self.port_name.clone(), id, timeout: self.timeout });
                }
                Err(other) => return Err(other),
            }
        }
        Ok(replies)
    }

    /// Sync Write: `length` bytes at `address` of each motor, one instruction, no answer.
    pub fn sync_write(&mut self, address: u16, length: u16, data: &[(u8, Vec<u8>)]) -> Result<(), DxlError> {
        let ids: Vec<u8> = data.iter().map(|(id, _)| *id).collect();
        check_id_set(&ids)?;
        check_length(4 + data.len() * (1 + usize::from(length)))?;
        if let Some((id, bytes)) = data.iter().find(|(_, bytes)| bytes.len() != usize::from(length)) {
            return Err(DxlError::InvalidRequest(format!(
                "sync write of {length} bytes at {address} has {} bytes for motor {id}",
                bytes.len()
            )));
        }
        let items: Vec<SyncWriteData<&[u8]>> =
            data.iter().map(|(id, bytes)| SyncWriteData { motor_id: *id, data: bytes.as_slice() }).collect();
        self.decoder.clear();
        self.bus.sync_write(address, length, &items).map_err(|e| self.write_error(e))
    }

    /// Reboot a motor: clears a latched hardware error, turns torque off, resets RAM items.
    pub fn reboot(&mut self, id: u8) -> Result<Reply, DxlError> {
        check_unicast_id(id)?;
        self.send(id, instruction::REBOOT, &[])?;
        self.receive_reply(id, 0, 10, &[])
    }

    /// Always refused, with nothing sent: a factory reset loses the IDs and baud rates the
    /// gripper's configuration depends on.
    pub fn factory_reset(&mut self, id: u8) -> Result<(), DxlError> {
        Err(DxlError::FactoryResetRefused { id })
    }

    /// Read the Hardware Error Status item of motor `id`.
    pub fn hardware_error(&mut self, id: u8) -> Result<HardwareErrorBits, DxlError> {
        let item = crate::control_table::HARDWARE_ERROR_STATUS;
        let reply = self.read(id, item.address, item.size)?;
        Ok(HardwareErrorBits(reply.data[0]))
    }

    fn send(&mut self, id: u8, instruction: u8, params: &[u8]) -> Result<(), DxlError> {
        let expects_reply = id != BROADCAST_ID
            || matches!(instruction, instruction::PING | instruction::SYNC_READ | instruction::BULK_READ);
        if expects_reply && self.dirty {
            self.drain()?;
        }
        self.decoder.clear();
        self.bus
            .write_instruction(id, instruction, params.len(), |buffer| buffer.copy_from_slice(params))
            .map_err(|e| self.write_error(e))
    }

    /// After a failed transaction, wait (at most one timeout) until the bus has been quiet for
    /// a few milliseconds, so that its late replies are not taken for the next one's.
    fn drain(&mut self) -> Result<(), DxlError> {
        let deadline = Instant::now() + self.timeout;
        let mut quiet_slices = 0;
        while quiet_slices < 3 && Instant::now() < deadline {
            match self.bus.serial_port().read(&mut self.read_chunk) {
                Ok(0) => return Err(self.io_error(io::ErrorKind::UnexpectedEof.into())),
                Ok(_) => quiet_slices = 0,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                    ) =>
                {
                    quiet_slices += 1
                }
                Err(e) => return Err(self.io_error(e)),
            }
        }
        self.dirty = false;
        Ok(())
    }

    /// Receive the status packet of motor `id` with `length` data bytes; `sent_before` is the
    /// number of instruction bytes still on the wire before the motor can answer, `later` the
    /// motors that answer after this one in the same instruction.
    fn receive_reply(&mut self, id: u8, length: usize, sent_before: usize, later: &[u8]) -> Result<Reply, DxlError> {
        let deadline = Instant::now() + self.timeout + self.transfer_time(sent_before + 11 + length);
        let packet = self.receive(Some(id), later, deadline)?;
        let code = packet.status_error() & 0x7F;
        if code != 0 {
            return Err(DxlError::Status { port: self.port_name.clone(), id, error: StatusError::from_code(code) });
        }
        let reply = reply_of(packet);
        if reply.data.len() != length {
            return Err(DxlError::UnexpectedLength {
                port: self.port_name.clone(),
                id,
                expected: length,
                actual: reply.data.len(),
            });
        }
        Ok(reply)
    }

    /// The next status packet (from `expected` if given) before `deadline`. A packet from a motor
    /// in `later` means `expected`'s never came; one from any other motor is a late answer to an
    /// earlier instruction and is skipped.
    fn receive(&mut self, expected: Option<u8>, later: &[u8], deadline: Instant) -> Result<Packet, DxlError> {
        let result = self.receive_packet(expected, later, deadline);
        // A broadcast ping ends in a timeout by design; anything else may leave late replies.
        self.dirty |= result.is_err() && expected.is_some();
        result
    }

    fn receive_packet(&mut self, expected: Option<u8>, later: &[u8], deadline: Instant) -> Result<Packet, DxlError> {
        loop {
            while let Some(decoded) = self.decoder.next_packet() {
                match decoded {
                    // An instruction packet is our own echo on a half-duplex adapter.
                    Ok(packet) if !packet.is_status() => continue,
                    Ok(packet) if expected.is_some_and(|id| id != packet.id) && !later.contains(&packet.id) => continue,
                    Ok(packet) => return self.check_id(packet, expected),
                    Err(frame @ FrameError::Crc { .. }) => {
                        return Err(DxlError::Crc { port: self.port_name.clone(), frame });
                    }
                    Err(frame) => return Err(DxlError::Malformed { port: self.port_name.clone(), frame }),
                }
            }
            if Instant::now() >= deadline {
                let id = expected.unwrap_or(BROADCAST_ID);
                return Err(DxlError::Timeout { port: self.port_name.clone(), id, timeout: self.timeout });
            }
            match self.bus.serial_port().read(&mut self.read_chunk) {
                Ok(0) => return Err(self.io_error(io::ErrorKind::UnexpectedEof.into())),
                Ok(n) => self.decoder.push(&self.read_chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(self.io_error(e)),
            }
        }
    }

    fn check_id(&self, packet: Packet, expected: Option<u8>) -> Result<Packet, DxlError> {
        match expected {
            Some(id) if id != packet.id => {
                Err(DxlError::UnexpectedId { port: self.port_name.clone(), expected: id, actual: packet.id })
            }
            _ => Ok(packet),
        }
    }

    /// Time `bytes` take on the wire: 10 bits each (start, 8 data, stop).
    fn transfer_time(&self, bytes: usize) -> Duration {
        let baud = u64::from(self.bus.baud_rate().max(1));
        Duration::from_nanos(bytes as u64 * 10 * 1_000_000_000 / baud)
    }

    fn write_error(&self, error: dynamixel2::WriteError) -> DxlError {
        match error {
            dynamixel2::WriteError::BufferTooSmall(e) => DxlError::InvalidRequest(format!(
                "packet of {} bytes does not fit the {}-byte buffer",
                e.required_size, e.total_size
            )),
            dynamixel2::WriteError::DiscardBuffer(e) | dynamixel2::WriteError::Write(e) => self.io_error(e),
        }
    }

    fn io_error(&self, error: io::Error) -> DxlError {
        let port = self.port_name.clone();
        let gone = matches!(error.raw_os_error(), Some(5 /* EIO */ | 6 /* ENXIO */ | 19 /* ENODEV */))
            || matches!(
                error.kind(),
                io::ErrorKind::BrokenPipe | io::ErrorKind::NotConnected | io::ErrorKind::UnexpectedEof
            );
        if gone { DxlError::Disconnected { port, error } } else { DxlError::Io { port, error } }
    }
}

fn reply_of(packet: Packet) -> Reply {
    let alert = packet.status_error() & 0x80 != 0;
    let data = packet.status_params().to_vec();
    Reply { id: packet.id, alert, data }
}

fn ping_info(reply: &Reply) -> PingInfo {
    PingInfo {
        id: reply.id,
        model: u16::from_le_bytes([reply.data[0], reply.data[1]]),
        firmware: reply.data[2],
        alert: reply.alert,
    }
}

fn check_unicast_id(id: u8) -> Result<(), DxlError> {
    if id > MAX_MOTOR_ID {
        return Err(DxlError::InvalidRequest(format!(
            "motor ID {id} is not a single motor (expected 0..={MAX_MOTOR_ID})"
        )));
    }
    Ok(())
}

fn check_id_set(ids: &[u8]) -> Result<(), DxlError> {
    if ids.is_empty() {
        return Err(DxlError::InvalidRequest("no motor IDs given".into()));
    }
    let mut seen = BTreeSet::new();
    for &id in ids {
        check_unicast_id(id)?;
        if !seen.insert(id) {
            return Err(DxlError::InvalidRequest(format!("motor ID {id} is listed twice")));
        }
    }
    Ok(())
}

fn check_length(parameters: usize) -> Result<(), DxlError> {
    if parameters > MAX_PARAMETERS {
        return Err(DxlError::InvalidRequest(format!(
            "{parameters} parameter bytes, at most {MAX_PARAMETERS} fit one packet"
        )));
    }
    Ok(())
}

/// `protocol::encode`, re-exported for users who want to build packets by hand.
pub use protocol::encode as encode_packet;

#[cfg(test)]
mod tests {
    use super::*;

    fn pair_bus() -> (DxlBus, SerialPort) {
        let (device, host) = SerialPort::pair().unwrap();
        (DxlBus::from_port(host, "pty", Duration::from_millis(20)).unwrap(), device)
    }

    fn read_packet(device: &mut SerialPort) -> Vec<u8> {
        device.set_read_timeout(Duration::from_millis(500)).unwrap();
        let mut decoder = Decoder::new();
        let mut buf = [0u8; 256];
        let mut raw = Vec::new();
        loop {
            let n = device.read(&mut buf).unwrap();
            raw.extend_from_slice(&buf[..n]);
            decoder.push(&buf[..n]);
            if decoder.next_packet().is_some() {
                return raw;
            }
        }
    }

    #[test]
    fn instructions_on_the_wire_are_the_e_manual_bytes() {
        let (mut bus, mut device) = pair_bus();
        bus.sync_write(116, 4, &[(1, 150u32.to_le_bytes().to_vec()), (2, 170u32.to_le_bytes().to_vec())]).unwrap();
        let expected = "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87";
        let expected: Vec<u8> = expected.split(' ').map(|b| u8::from_str_radix(b, 16).unwrap()).collect();
        assert_eq!(read_packet(&mut device), expected);
    }

    #[test]
    fn stuffed_instructions_from_dynamixel2_match_our_framing() {
        let (mut bus, mut device) = pair_bus();
        // Homing Offset = -131073 (FF FF FD FF) needs stuffing; nobody answers, so it times out.
        let err = bus.write(1, 20, &(-131073i32).to_le_bytes()).unwrap_err();
        assert!(matches!(err, DxlError::Timeout { id: 1, .. }), "{err}");
        assert_eq!(read_packet(&mut device), protocol::encode(1, 0x03, &[0x14, 0x00, 0xFF, 0xFF, 0xFD, 0xFF]));
    }

    #[test]
    fn bad_requests_fail_before_anything_is_sent() {
        let (mut bus, mut device) = pair_bus();
        assert!(matches!(bus.ping(253), Err(DxlError::InvalidRequest(_))));
        assert!(matches!(bus.sync_read(&[1, 2, 1], 132, 4), Err(DxlError::InvalidRequest(_))));
        assert!(matches!(bus.sync_read(&[], 132, 4), Err(DxlError::InvalidRequest(_))));
        assert!(matches!(bus.sync_write(116, 4, &[(1, vec![0; 3])]), Err(DxlError::InvalidRequest(_))));
        assert!(matches!(bus.factory_reset(1), Err(DxlError::FactoryResetRefused { id: 1 })));
        device.set_read_timeout(Duration::from_millis(30)).unwrap();
        let mut buf = [0u8; 16];
        assert_eq!(device.read(&mut buf).unwrap_err().kind(), io::ErrorKind::TimedOut);
    }

    #[test]
    fn an_unknown_port_names_the_path() {
        let err = DxlBus::open("/dev/does-not-exist-pinch", 57600, Duration::from_millis(10)).unwrap_err();
        assert!(err.to_string().contains("/dev/does-not-exist-pinch"), "{err}");
    }

    #[test]
    fn a_baud_rate_below_the_slowest_dynamixel_rate_is_refused_before_the_port_is_opened() {
        for baud in [0, 1, MIN_BAUD - 1] {
            let err = DxlBus::open("/dev/null", baud, Duration::from_millis(10)).unwrap_err();
            assert!(matches!(err, DxlError::BadBaud { .. }), "{baud}: {err}");
            assert!(err.to_string().contains("at least 9600"), "{err}");
        }
    }

    #[test]
    fn status_errors_are_typed() {
        let (mut bus, device) = pair_bus();
        device.write_all(&protocol::Packet::status(3, 0x07, &[]).encode()).unwrap();
        // The reply is already waiting, but `send` discards stale input: write it after sending.
        let handle = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(5));
            device.write_all(&protocol::Packet::status(3, 0x07, &[]).encode()).unwrap();
            device
        });
        let err = bus.write(3, 64, &[1]).unwrap_err();
        let _device = handle.join().unwrap();
        assert!(matches!(err, DxlError::Status { id: 3, error: StatusError::Access, .. }), "{err}");
    }
}
