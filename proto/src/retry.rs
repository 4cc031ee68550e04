//! When a read over zenoh is asked again (the CLI's `Remote`, the gateway's
//! `Rigs::read`): a query that ends with no reply long before its timeout
//! could not have waited for the rig. zenoh 1.10 can end a client's query
//! through a router with zero replies within milliseconds while the rig's
//! queryable is declared, and answer the same query a moment later
//! (eclipse-zenoh/zenoh#2767, #2516; seen in tests/tests/e2e/lab_netns.rs as a
//! `run --wait` that lost the rig's status right after starting its run).
//! Such a read is asked again for a short while. A write is never asked
//! again: one that reached the rig would be done twice.

use std::time::{Duration, Instant};

/// How long reads are asked again after ending at once with no reply.
pub const READ_RETRY_FOR: Duration = Duration::from_secs(2);
/// The pause between two asks.
pub const READ_RETRY_PAUSE: Duration = Duration::from_millis(100);

/// The asks of one read.
#[derive(Debug, Clone, Copy)]
pub struct ReadRetry {
    first: Instant,
    timeout: Duration,
}

impl ReadRetry {
    /// A read whose queries each wait `timeout` for a reply.
    pub fn new(timeout: Duration) -> Self {
        Self { first: Instant::now(), timeout }
    }

    /// After a query asked at `asked` ended with no reply: the pause before
    /// asking again, or None to give up (it waited long enough to have heard
    /// the rig, or the read has been asked again for [`READ_RETRY_FOR`]).
    pub fn again(&self, asked: Instant) -> Option<Duration> {
        let at_once = asked.elapsed() < self.timeout / 2;
        (at_once && self.first.elapsed() + READ_RETRY_PAUSE < READ_RETRY_FOR.min(self.timeout)).then_some(READ_RETRY_PAUSE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_query_that_ended_at_once_is_asked_again_and_one_that_waited_is_not() {
        let r = ReadRetry::new(Duration::from_secs(10));
        assert_eq!(r.again(Instant::now()), Some(READ_RETRY_PAUSE));
        // it waited past half its timeout: the rig had its chance to answer
        assert_eq!(r.again(Instant::now() - Duration::from_secs(6)), None);
    }

    #[test]
    fn reads_are_asked_again_for_a_bounded_while() {
        let long_ago = Instant::now() - READ_RETRY_FOR;
        let r = ReadRetry { first: long_ago, timeout: Duration::from_secs(10) };
        assert_eq!(r.again(Instant::now()), None);
        // never for longer than the timeout itself
        let r = ReadRetry { first: Instant::now() - Duration::from_millis(950), timeout: Duration::from_secs(1) };
        assert_eq!(r.again(Instant::now()), None);
    }
}
