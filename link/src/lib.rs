//! `fingerlab-link`: the serial link between the server and the rig's
//! microcontroller, protocol version 1 (firmware/PROTOCOL.md;
//! docs/ARCHITECTURE.md, Backends). Issue 7.
//!
//! - [`frame`]: packets, CRC-16/CCITT-FALSE, COBS framing and the streaming
//!   decoder that resynchronises after garbage;
//! - [`msg`]: the host and board messages and their byte layouts;
//! - [`board`]: the board's rules (configuration, set-point, the vent rule),
//!   run by the simulator `fingerlab-mcu-sim` and mirrored by the sketch in
//!   firmware/fingerlab_mcu/;
//! - [`pty`]: the pseudo-terminal the simulator speaks on.
//!
//! The decoder's fuzz target (docs/QUALITY.md R2) runs on stable as property
//! tests in `tests/codec.rs` (`fuzz_one`, the target's body: the decoder and
//! both message parsers): arbitrary byte streams and streams of arbitrary
//! well-framed packets, in arbitrary splits, never panic it, what a parser
//! accepts encodes back to the same packet, and every valid frame embedded
//! in garbage is recovered.
//! `cargo test -p fingerlab-link --test integration codec::` runs 2000 cases a property;
//! `PROPTEST_CASES=1000000 cargo test --release -p fingerlab-link --test integration codec::`
//! is a long fuzzing session (a failure prints a minimal input and is stored
//! under `tests/codec.proptest-regressions`, to commit).
//! With a nightly toolchain, `link/fuzz/` is a cargo-fuzz target of the same
//! decoder (its own workspace, no lockfile committed; the README's test
//! command builds it where nightly is installed):
//! `cargo install cargo-fuzz && cd link/fuzz && cargo +nightly fuzz run decoder`.

#![warn(missing_docs)]

pub mod board;
pub mod frame;
pub mod msg;
pub mod pty;

pub use frame::{DecodeError, Decoder, Frame, Packet, VERSION};
pub use msg::{BoardConfig, BoardMsg, ErrorCode, HostMsg, Status};
