//! Any bytes into the streaming decoder: no panic, at most one outcome per
//! delimiter, and every checked packet parses (or is refused) as a host and
//! as a board message without panicking either; what a parser accepts
//! encodes back to the same packet. `link/tests/integration/codec.rs` (`fuzz_one`) runs
//! the same body on stable.
#![no_main]

use fingerlab_link::{BoardMsg, Decoder, HostMsg};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut d = Decoder::new();
    let mut outcomes = 0usize;
    d.feed(data, |r| {
        outcomes += 1;
        if let Ok(p) = r {
            if let Ok(m) = HostMsg::parse(&p) {
                assert_eq!(m.packet(p.seq), p);
            }
            if let Ok(m) = BoardMsg::parse(&p) {
                assert_eq!(m.packet(p.seq), p);
            }
        }
    });
    assert!(outcomes <= data.iter().filter(|b| **b == 0).count());
    assert!(d.pending() <= fingerlab_link::frame::MAX_FRAME);
});
