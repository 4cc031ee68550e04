//! The codec against the test vectors of firmware/PROTOCOL.md (the
//! sketch's self-test uses the same bytes), and the decoder's fuzz target
//! on stable (docs/QUALITY.md R2): [`fuzz_one`] does what `link/fuzz`'s target
//! does (the decoder, then both message parsers on every checked packet)
//! and checks more: arbitrary byte streams, and streams of arbitrary
//! well-framed packets (any type, version and length, which random bytes
//! almost never give) in garbage, never panic it; what a parser accepts is
//! exactly what encoding it gives back; every valid frame embedded in
//! garbage comes out.

use fingerlab_link::frame::{DecodeError, Decoder, MAX_PAYLOAD, Packet};
use fingerlab_link::msg::{BoardConfig, BoardMsg, HostMsg, Status};
use proptest::prelude::*;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
}

/// (name, frame on the wire, host message or board message, seq).
type Vector = (&'static str, Vec<u8>, Result<HostMsg, BoardMsg>, u16);

/// The table of PROTOCOL.md, "Test vectors".
fn vectors() -> Vec<Vector> {
    let cfg = BoardConfig { vent_timeout_ms: 300, full_scale_centi_kpa: 10_000, output_max: 4095, output_zero: 0 };
    let status = Status { flags: 0x0D, setpoint_centi_kpa: 2500, pressure_centi_kpa: 2437, angle_urad: 523_599 };
    vec![
        ("HEARTBEAT seq 0", hex("00 03 01 03 01 03 24 AB 00"), Ok(HostMsg::Heartbeat), 0),
        ("SETPOINT 25.00 kPa seq 0x0102", hex("00 09 01 02 02 01 C4 09 D2 9E 00"), Ok(HostMsg::Setpoint { centi_kpa: 2500 }), 0x0102),
        ("CONFIG 300 ms, 100 kPa = 4095, zero 0, seq 1", hex("00 04 01 01 01 07 2C 01 10 27 FF 0F 01 03 48 F0 00"), Ok(HostMsg::Config(cfg)), 1),
        ("BEGIN seed 5 seq 7", hex("00 04 01 04 07 02 05 01 01 01 01 01 01 03 8F 82 00"), Ok(HostMsg::Begin { seed: 5 }), 7),
        ("STATUS seq 0x0102", hex("00 0D 01 81 02 01 0D C4 09 85 09 4F FD 07 03 35 C7 00"), Err(BoardMsg::Status(status)), 0x0102),
        ("ERROR not configured seq 3", hex("00 04 01 82 03 02 04 03 FB 7A 00"), Err(BoardMsg::Error { code: 4, detail: 0 }), 3),
    ]
}

fn decode_all(bytes: &[u8]) -> Vec<Result<Packet, DecodeError>> {
    Decoder::decode_all(bytes)
}

#[test]
fn the_protocol_test_vectors_encode_and_decode() {
    for (name, wire, msg, seq) in vectors() {
        let encoded = match msg {
            Ok(h) => h.encode(seq),
            Err(b) => b.encode(seq),
        };
        assert_eq!(encoded.as_bytes(), &wire[..], "{name}");
        let got = decode_all(&wire);
        assert_eq!(got.len(), 1, "{name}");
        let p = got[0].unwrap();
        assert_eq!(p.seq, seq, "{name}");
        match msg {
            Ok(h) => assert_eq!(HostMsg::parse(&p), Ok(h), "{name}"),
            Err(b) => assert_eq!(BoardMsg::parse(&p), Ok(b), "{name}"),
        }
    }
}

#[test]
fn status_units() {
    let s = Status { flags: 0x0D, setpoint_centi_kpa: 2500, pressure_centi_kpa: 2437, angle_urad: 523_599 };
    assert_eq!(s.pressure_pa(), Some(24_370.0));
    assert!((s.angle_rad().unwrap() - 523_599.0 * 1e-6).abs() < 1e-12);
    assert_eq!(Status { flags: 0x01, ..s }.angle_rad(), None);
    assert_eq!(fingerlab_link::msg::centi_kpa(25_004.0), 2500);
    assert_eq!(fingerlab_link::msg::centi_kpa(-3.0), 0);
    assert_eq!(fingerlab_link::msg::centi_kpa(f64::NAN), 0);
}

fn any_packet() -> impl Strategy<Value = Packet> {
    (any::<u8>(), any::<u16>(), proptest::collection::vec(any::<u8>(), 0..=MAX_PAYLOAD)).prop_map(|(k, s, p)| Packet::new(k, s, &p))
}

/// A packet of any version (mostly 1), any type (mostly a known one) and
/// any length (mostly one a message has).
fn wild_packet() -> impl Strategy<Value = Packet> {
    let version = prop_oneof![4 => Just(fingerlab_link::VERSION), 1 => any::<u8>()];
    let kind = prop_oneof![4 => prop::sample::select(vec![0x01u8, 0x02, 0x03, 0x04, 0x81, 0x82]), 1 => any::<u8>()];
    let len = prop_oneof![3 => prop::sample::select(vec![0usize, 2, 8, 9]), 1 => 0..=MAX_PAYLOAD];
    let payload = len.prop_flat_map(|n| proptest::collection::vec(any::<u8>(), n));
    (version, kind, any::<u16>(), payload).prop_map(|(v, k, s, p)| {
        let mut packet = Packet::new(k, s, &p);
        packet.version = v;
        packet
    })
}

/// What one fuzz input did.
#[derive(Debug, Default, Clone, Copy)]
struct Outcomes {
    decoded: usize,
    host_ok: usize,
    board_ok: usize,
    refused: usize,
}

/// The cargo-fuzz target's body (link/fuzz/fuzz_targets/decoder.rs), fed in
/// `split`-byte chunks: the decoder, and both parsers on every checked
/// packet. Panics (the failure a fuzzer finds) when the decoder gives more
/// outcomes than delimiters, or a parser accepts a packet that its message
/// does not encode back to.
fn fuzz_one(data: &[u8], split: usize) -> Outcomes {
    let mut d = Decoder::new();
    let mut o = Outcomes::default();
    for chunk in data.chunks(split.max(1)) {
        d.feed(chunk, |r| {
            o.decoded += 1;
            let Ok(p) = r else { return };
            match HostMsg::parse(&p) {
                Ok(m) => {
                    assert_eq!(m.packet(p.seq), p, "host message {m:?} from {p:?}");
                    o.host_ok += 1;
                }
                Err(_) => o.refused += 1,
            }
            match BoardMsg::parse(&p) {
                Ok(m) => {
                    assert_eq!(m.packet(p.seq), p, "board message {m:?} from {p:?}");
                    o.board_ok += 1;
                }
                Err(_) => o.refused += 1,
            }
        });
    }
    assert!(o.decoded <= data.iter().filter(|b| **b == 0).count(), "more outcomes than delimiters");
    assert!(d.pending() <= fingerlab_link::frame::MAX_FRAME);
    o
}

/// Garbage and well-framed wild packets, interleaved.
fn framed_stream() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec((proptest::collection::vec(any::<u8>(), 0..40), wild_packet()), 1..16).prop_map(|items| {
        let mut stream = vec![];
        for (garbage, p) in &items {
            stream.extend_from_slice(garbage);
            stream.extend_from_slice(p.encode().as_bytes());
        }
        stream
    })
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000)
}

/// The framed streams reach every parser path: messages of both sides
/// accepted and packets refused (a generator that never got past the CRC,
/// as random bytes do not, would exercise the decoder alone).
#[test]
fn the_stable_fuzz_reaches_the_parsers() {
    use proptest::test_runner::{Config, TestRunner};
    let total = std::cell::Cell::new(Outcomes::default());
    let mut runner = TestRunner::new(Config { cases: 500, ..Config::default() });
    runner
        .run(&(framed_stream(), 1usize..64), |(data, split)| {
            let o = fuzz_one(&data, split);
            let t = total.get();
            total.set(Outcomes {
                decoded: t.decoded + o.decoded,
                host_ok: t.host_ok + o.host_ok,
                board_ok: t.board_ok + o.board_ok,
                refused: t.refused + o.refused,
            });
            Ok(())
        })
        .unwrap();
    let t = total.get();
    println!("{t:?}");
    assert!(t.host_ok > 100 && t.board_ok > 100 && t.refused > 100, "{t:?}");
}

proptest! {
    // 2000 cases a property by default; PROPTEST_CASES=1000000 for a long fuzzing session
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// Fuzz on stable: any bytes at all, fed in any split, through the
    /// decoder and both parsers ([`fuzz_one`]).
    #[test]
    fn arbitrary_streams_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096), split in 1usize..64) {
        fuzz_one(&bytes, split);
    }

    /// Fuzz on stable: well-framed packets of any version, type and length
    /// in garbage, some bytes flipped, in any split ([`fuzz_one`]).
    #[test]
    fn framed_wild_packets_never_panic(mut data in framed_stream(), flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4), split in 1usize..64) {
        for (at, x) in flips {
            let i = at.index(data.len());
            data[i] ^= x;
        }
        fuzz_one(&data, split);
    }

    /// Every valid frame between arbitrary garbage is recovered, in order.
    #[test]
    fn frames_embedded_in_garbage_are_recovered(
        items in proptest::collection::vec((proptest::collection::vec(any::<u8>(), 0..300), any_packet()), 1..20),
        tail in proptest::collection::vec(any::<u8>(), 0..100),
    ) {
        let mut stream = vec![];
        for (garbage, p) in &items {
            stream.extend_from_slice(garbage);
            stream.extend_from_slice(p.encode().as_bytes());
        }
        stream.extend_from_slice(&tail);
        let got: Vec<Packet> = decode_all(&stream).into_iter().filter_map(Result::ok).collect();
        let want: Vec<Packet> = items.iter().map(|(_, p)| *p).collect();
        // garbage can, rarely, hold a valid frame of its own: the sent ones are a subsequence
        let mut it = got.iter();
        for w in &want {
            prop_assert!(it.any(|g| g == w), "frame {:?} lost", w);
        }
    }

    /// CRC-16 catches every single-bit error in a packet: one flipped bit
    /// anywhere is a bad checksum, never a packet.
    #[test]
    fn one_flipped_bit_is_a_bad_checksum(p in any_packet(), at in any::<prop::sample::Index>(), bit in 0u8..8) {
        let mut raw = [0u8; fingerlab_link::frame::MAX_PACKET];
        let n = p.to_bytes(&mut raw);
        raw[at.index(n)] ^= 1 << bit;
        let mut wire = vec![0u8; cobs::max_encoding_length(n) + 2];
        let m = cobs::encode(&raw[..n], &mut wire[1..]);
        wire.truncate(m + 2);
        *wire.last_mut().unwrap() = 0;
        let got = decode_all(&wire);
        prop_assert_eq!(got, vec![Err(DecodeError::Checksum)]);
    }

    /// Host and board messages survive the round trip.
    #[test]
    fn messages_round_trip(sp in any::<u16>(), seed in any::<u64>(), seq in any::<u16>(), f in any::<u8>(), pr in any::<u16>(), a in any::<i32>()) {
        for m in [HostMsg::Setpoint { centi_kpa: sp }, HostMsg::Begin { seed }, HostMsg::Heartbeat] {
            let got = decode_all(m.encode(seq).as_bytes());
            prop_assert_eq!(HostMsg::parse(&got[0].unwrap()), Ok(m));
        }
        let b = BoardMsg::Status(Status { flags: f, setpoint_centi_kpa: sp, pressure_centi_kpa: pr, angle_urad: a });
        let got = decode_all(b.encode(seq).as_bytes());
        prop_assert_eq!(BoardMsg::parse(&got[0].unwrap()), Ok(b));
    }
}
