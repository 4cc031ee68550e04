//! Any bytes into the streaming decoder: no panic, at most one outcome per
//! delimiter, and every checked packet parses (or is refused) as a message
//! without panicking either.
#![no_main]

use fingerlab_link::{BoardMsg, Decoder, HostMsg};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut d = Decoder::new();
    let mut outcomes = 0usize;
    d.feed(data, |r| {
        outcomes += 1;
        if let Ok(p) = r {
            let _ = HostMsg::parse(&p);
            let _ = BoardMsg::parse(&p);
        }
    });
    assert!(outcomes <= data.iter().filter(|b| **b == 0).count());
});
