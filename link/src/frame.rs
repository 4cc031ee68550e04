//! Framing of the link (firmware/PROTOCOL.md, "Frames"): a packet
//! `version | type | seq (u16 LE) | payload | CRC-16 (LE)` is COBS-encoded
//! and sent between two `0x00` delimiters. The streaming [`Decoder`] takes
//! bytes as they come, never allocates, and resynchronises at the next
//! delimiter after garbage, a bad checksum or an overlong run.

use crc::{CRC_16_IBM_3740, Crc};

/// Protocol version carried in every packet.
pub const VERSION: u8 = 1;
/// Largest payload of any message.
pub const MAX_PAYLOAD: usize = 16;
/// Header: version, type, seq.
pub const HEADER_LEN: usize = 4;
/// Largest packet: header, payload, CRC.
pub const MAX_PACKET: usize = HEADER_LEN + MAX_PAYLOAD + 2;
/// Largest frame on the wire: leading delimiter, COBS of the largest packet, trailing delimiter.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_PACKET) + 2;

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection; catalogue name CRC-16/IBM-3740, check 0x29B1).
pub const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);

/// A checked packet: the CRC matched; the version and type are not interpreted yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet {
    /// Protocol version of the sender.
    pub version: u8,
    /// Message type.
    pub kind: u8,
    /// Sequence number.
    pub seq: u16,
    len: u8,
    payload: [u8; MAX_PAYLOAD],
}

impl Packet {
    /// A packet of this version (payloads longer than [`MAX_PAYLOAD`] are cut).
    pub fn new(kind: u8, seq: u16, payload: &[u8]) -> Self {
        let len = payload.len().min(MAX_PAYLOAD);
        let mut p = [0u8; MAX_PAYLOAD];
        p[..len].copy_from_slice(&payload[..len]);
        Self { version: VERSION, kind, seq, len: len as u8, payload: p }
    }

    /// The payload.
    pub fn payload(&self) -> &[u8] {
        &self.payload[..self.len as usize]
    }

    /// The bytes before COBS: header, payload, CRC (LE).
    pub fn to_bytes(&self, out: &mut [u8; MAX_PACKET]) -> usize {
        let n = HEADER_LEN + self.len as usize;
        out[0] = self.version;
        out[1] = self.kind;
        out[2..4].copy_from_slice(&self.seq.to_le_bytes());
        out[HEADER_LEN..n].copy_from_slice(self.payload());
        let crc = CRC16.checksum(&out[..n]);
        out[n..n + 2].copy_from_slice(&crc.to_le_bytes());
        n + 2
    }

    /// The frame on the wire.
    pub fn encode(&self) -> Frame {
        self.encode_crc_xor(0)
    }

    /// Fault injection: the frame with its CRC inverted (a well-formed frame that fails the check).
    pub fn encode_bad_crc(&self) -> Frame {
        self.encode_crc_xor(0xFFFF)
    }

    fn encode_crc_xor(&self, xor: u16) -> Frame {
        let mut raw = [0u8; MAX_PACKET];
        let n = self.to_bytes(&mut raw);
        let crc = u16::from_le_bytes([raw[n - 2], raw[n - 1]]) ^ xor;
        raw[n - 2..n].copy_from_slice(&crc.to_le_bytes());
        let mut f = Frame { bytes: [0u8; MAX_FRAME], len: 0 };
        let m = cobs::encode(&raw[..n], &mut f.bytes[1..MAX_FRAME - 1]);
        // bytes[0] and bytes[m + 1] stay 0: the delimiters
        f.len = m + 2;
        f
    }
}

/// An encoded frame, ready to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    bytes: [u8; MAX_FRAME],
    len: usize,
}

impl Frame {
    /// The bytes to write.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// Why a delimited chunk was not a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Not valid COBS (garbage).
    #[error("not a COBS frame")]
    Cobs,
    /// Shorter than a header and CRC.
    #[error("frame too short")]
    Short,
    /// Longer than any packet (the rest up to the next delimiter is skipped).
    #[error("frame too long")]
    Overlong,
    /// The CRC did not match.
    #[error("bad checksum")]
    Checksum,
}

impl DecodeError {
    /// Stable code.
    pub fn code(self) -> &'static str {
        match self {
            Self::Cobs => "link.garbage",
            Self::Short => "link.short_frame",
            Self::Overlong => "link.overlong_frame",
            Self::Checksum => "link.bad_checksum",
        }
    }
}

/// Checks one COBS chunk (without delimiters).
pub fn decode_chunk(chunk: &[u8]) -> Result<Packet, DecodeError> {
    if chunk.len() > MAX_FRAME - 2 {
        return Err(DecodeError::Overlong);
    }
    let mut raw = [0u8; MAX_FRAME];
    let n = cobs::decode(chunk, &mut raw).map_err(|_| DecodeError::Cobs)?;
    if n < HEADER_LEN + 2 {
        return Err(DecodeError::Short);
    }
    if n > MAX_PACKET {
        return Err(DecodeError::Overlong);
    }
    let body = n - 2;
    let crc = u16::from_le_bytes([raw[body], raw[body + 1]]);
    if CRC16.checksum(&raw[..body]) != crc {
        return Err(DecodeError::Checksum);
    }
    let mut p = Packet::new(raw[1], u16::from_le_bytes([raw[2], raw[3]]), &raw[HEADER_LEN..body]);
    p.version = raw[0];
    Ok(p)
}

/// The streaming decoder: bytes in, packets (or reasons) out at each delimiter.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overlong: bool,
    discarded: u64,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self { buf: [0u8; MAX_FRAME], len: 0, overlong: false, discarded: 0 }
    }

    /// One byte; at a delimiter that ends a non-empty chunk, its outcome.
    pub fn push(&mut self, byte: u8) -> Option<Result<Packet, DecodeError>> {
        if byte == 0 {
            let out = if self.overlong {
                Some(Err(DecodeError::Overlong))
            } else if self.len == 0 {
                None // idle delimiters (a frame's leading one) are not frames
            } else {
                let r = decode_chunk(&self.buf[..self.len]);
                if r.is_err() {
                    self.discarded += self.len as u64;
                }
                Some(r)
            };
            self.len = 0;
            self.overlong = false;
            return out;
        }
        if self.overlong {
            self.discarded += 1;
            return None;
        }
        if self.len == self.buf.len() {
            self.overlong = true;
            self.discarded += self.len as u64 + 1;
            self.len = 0;
            return None;
        }
        self.buf[self.len] = byte;
        self.len += 1;
        None
    }

    /// Every byte of `bytes`, calling `f` with each outcome.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Result<Packet, DecodeError>)) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                f(r);
            }
        }
    }

    /// Every outcome of a whole byte string, from a fresh decoder (tests, tools).
    pub fn decode_all(bytes: &[u8]) -> Vec<Result<Packet, DecodeError>> {
        let mut d = Self::new();
        let mut out = vec![];
        d.feed(bytes, |r| out.push(r));
        out
    }

    /// Bytes held since the last delimiter (a partial frame, or garbage).
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Bytes thrown away so far: chunks that were not packets, and overlong runs
    /// (counted as they come, so garbage without delimiters shows at once).
    pub fn discarded(&self) -> u64 {
        self.discarded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(bytes: &[u8]) -> Vec<Result<Packet, DecodeError>> {
        Decoder::decode_all(bytes)
    }

    #[test]
    fn crc_is_ccitt_false() {
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn round_trip_and_delimiters() {
        let p = Packet::new(0x02, 0x0102, &[0xC4, 0x09]);
        let f = p.encode();
        let b = f.as_bytes();
        assert_eq!(b[0], 0);
        assert_eq!(*b.last().unwrap(), 0);
        assert!(!b[1..b.len() - 1].contains(&0));
        assert_eq!(decode_all(b), vec![Ok(p)]);
    }

    #[test]
    fn a_flipped_bit_is_a_bad_checksum_and_the_next_frame_decodes() {
        let p = Packet::new(0x81, 7, &[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        let mut bad = p.encode().as_bytes().to_vec();
        bad[5] ^= 0x10;
        if bad[5] == 0 {
            bad[5] = 0x55;
        }
        let mut stream = bad;
        stream.extend_from_slice(p.encode().as_bytes());
        let out = decode_all(&stream);
        assert_eq!(out.len(), 2);
        assert!(out[0].is_err());
        assert_eq!(out[1], Ok(p));
    }

    #[test]
    fn overlong_garbage_is_skipped_once() {
        let mut stream = vec![0x11u8; 500];
        let p = Packet::new(0x03, 1, &[]);
        stream.extend_from_slice(p.encode().as_bytes());
        assert_eq!(decode_all(&stream), vec![Err(DecodeError::Overlong), Ok(p)]);
        let mut d = Decoder::new();
        d.feed(&[0x11; 100], |_| {});
        assert_eq!(d.discarded(), 100 - d.pending() as u64);
        assert!(d.discarded() > 0, "garbage without a delimiter shows before one comes");
        assert_eq!(decode_all(&[0, 0, 0]), vec![]);
        assert_eq!(decode_all(&[0, 1, 0]), vec![Err(DecodeError::Short)]);
    }
}
