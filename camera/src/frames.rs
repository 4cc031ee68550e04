//! The frame transport between the camera process and the server
//! (docs/ARCHITECTURE.md, Processes): two iceoryx2 publish-subscribe services under one
//! prefix (`fingerlab/<rig>` by default). ("Link" is the serial protocol of
//! the `fingerlab-link` crate; this is "frames".)
//!
//! - `<prefix>/camera/frames`: camera -> server. Each sample is a
//!   [`FrameHeader`] (user header) and the pixels (a `[u8]` slice payload).
//!   The camera loans a sample from its fixed pool, renders or copies the
//!   pixels straight into it through a [`FrameWriter`] and sends it; the
//!   server's vision reads the pixels where they lie. Nothing copies the
//!   pixel buffer in between.
//!
//! Soundness: the loaned payload is uninitialised shared memory, and sending
//! it declares it initialised. The frame source never sees the raw payload:
//! it appends bytes through a [`FrameWriter`] (a cursor), and
//! [`FramePublisher::publish`] sends the sample only when that same writer
//! reports every byte written. No safe code, however wrong, can make an
//! uninitialised byte reach a subscriber ([`writer`] argues it).
//!
//! Miri: the writer's and the YUYV conversion's tests run under it
//! (`cargo +nightly miri test -p fingerlab-camera --lib -- frames::writer yuyv`,
//! 7 tests, no undefined behaviour found). This module's own tests cannot:
//! creating an iceoryx2 node calls `getpwuid_r`, a foreign function Miri
//! does not emulate (and shared memory, `mmap` and futexes across processes
//! follow), so the one `unsafe` here rests on the argument beside it and on
//! the writer's tested invariant.
//! - `<prefix>/camera/truth`: server -> camera. The twin's true visible
//!   angle, one small [`TruthMsg`] per loop step, for the synthetic camera.
//!
//! Quality of service: subscribers have a small buffer with safe overflow
//! (the oldest unread frame is replaced), and publishers discard instead of
//! waiting, so a slow or stopped server never blocks the camera. Frames a
//! subscriber never saw show up as gaps in [`FrameHeader::seq`] and are
//! counted by [`FrameSubscriber`].

use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::anyhow;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

pub mod writer;
pub use writer::{FrameWriter, Incomplete};

/// Pixel format code of 8-bit RGB, rows top to bottom, no padding.
pub const PIXEL_RGB8: u32 = 1;

/// Version of the frame and truth message layouts.
pub const FRAMES_VERSION: u32 = 1;

/// What precedes the pixels of every frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("fingerlab_frame_header_v1")]
pub struct FrameHeader {
    /// Frame number since the camera started (gaps are lost frames).
    pub seq: u64,
    /// When the frame was captured: its pixels complete, just before it is
    /// sent (ns since the Unix epoch, the system clock, so comparable across processes).
    pub capture_unix_ns: u64,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// [`PIXEL_RGB8`].
    pub pixel_format: u32,
    /// [`FRAMES_VERSION`].
    pub version: u32,
    /// The truth sample this frame was rendered from (synthetic source), or `u64::MAX`.
    pub truth_seq: u64,
    /// The angle it was rendered at (rad), or NaN.
    pub truth_angle_rad: f64,
}

impl Default for FrameHeader {
    fn default() -> Self {
        Self {
            seq: 0,
            capture_unix_ns: 0,
            width: 0,
            height: 0,
            pixel_format: PIXEL_RGB8,
            version: FRAMES_VERSION,
            truth_seq: u64::MAX,
            truth_angle_rad: f64::NAN,
        }
    }
}

impl FrameHeader {
    /// Bytes of pixels this header announces.
    pub fn pixel_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }
}

/// The twin's truth for the synthetic camera.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("fingerlab_truth_v1")]
pub struct TruthMsg {
    /// Loop step it belongs to.
    pub seq: u64,
    /// The angle the camera would see: `theta + Delta_d` (rad).
    pub angle_rad: f64,
    /// When it was published (ns since the Unix epoch).
    pub unix_ns: u64,
}

/// Where and how big: both ends must use the same values.
#[derive(Debug, Clone, PartialEq)]
pub struct FramesConfig {
    /// Service name prefix (`fingerlab/<rig>`).
    pub prefix: String,
    /// The largest frame (bytes) a publisher starts with; larger frames grow the pool.
    pub max_frame_bytes: usize,
    /// Frames each subscriber buffers before the oldest is replaced.
    pub subscriber_buffer: usize,
    /// Subscribers the frame service admits (the server, a viewer, a benchmark).
    pub max_subscribers: usize,
}

impl FramesConfig {
    /// The default frame services of rig `rig`: 640x480 RGB frames, two buffered.
    pub fn for_rig(rig: &str) -> Self {
        Self { prefix: format!("fingerlab/{rig}"), max_frame_bytes: 640 * 480 * 3, subscriber_buffer: 2, max_subscribers: 4 }
    }

    fn frames_name(&self) -> String {
        format!("{}/camera/frames", self.prefix)
    }

    fn truth_name(&self) -> String {
        format!("{}/camera/truth", self.prefix)
    }
}

/// An iceoryx2 error as an `anyhow` error with context.
fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> anyhow::Error {
    move |e| anyhow!("iceoryx2: {what}: {e:?}")
}

/// Now, ns since the Unix epoch.
pub fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// A node of this process. Signal handling is left to the process.
pub fn node(name: &str) -> anyhow::Result<Node<ipc::Service>> {
    // iceoryx2 warns that no config file is loaded (its defaults are ours); keep its errors
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| set_log_level(LogLevel::Error));
    let name: NodeName = name.try_into().map_err(ipc("node name"))?;
    NodeBuilder::new().name(&name).signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(ipc("create node"))
}

type FrameService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], FrameHeader>;
type TruthService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, TruthMsg, ()>;

fn frame_service(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<FrameService> {
    let name: ServiceName = cfg.frames_name().as_str().try_into().map_err(ipc("service name"))?;
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(cfg.subscriber_buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .max_subscribers(cfg.max_subscribers)
        // a camera killed without cleanup leaves its publisher until iceoryx2 reclaims it
        .max_publishers(2)
        .open_or_create()
        .map_err(ipc("frame service"))
}

fn truth_service(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<TruthService> {
    let name: ServiceName = cfg.truth_name().as_str().try_into().map_err(ipc("service name"))?;
    node.service_builder(&name)
        .publish_subscribe::<TruthMsg>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(4)
        .history_size(0)
        .max_subscribers(cfg.max_subscribers)
        .max_publishers(2)
        .open_or_create()
        .map_err(ipc("truth service"))
}

/// The camera's end of the frame service.
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, [u8], FrameHeader>,
    seq: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames that could not be loaned or sent (pool exhausted): dropped at the camera.
    pub dropped: u64,
    /// Frames the source did not write completely: never sent (a source bug).
    pub incomplete: u64,
}

impl FramePublisher {
    /// Opens (or creates) the frame service and a publisher on it.
    pub fn new(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<Self> {
        let service = frame_service(node, cfg)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(cfg.max_frame_bytes)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(ipc("frame publisher"))?;
        Ok(Self { publisher, seq: 0, sent: 0, dropped: 0, incomplete: 0 })
    }

    /// Loans a sample for a `width x height` RGB frame, lets `fill` write
    /// its pixels in place through a [`FrameWriter`] over the sample, and
    /// sends it if `fill` returns `true` *and* the writer is full (every byte
    /// written). Returns the frame's sequence number, or `None` when nothing
    /// was sent: a failed loan or send is counted in `dropped`, a frame that
    /// `fill` left incomplete in `incomplete`, a `false` from `fill` (the
    /// source has no frame) in neither.
    pub fn publish(&mut self, width: u32, height: u32, truth: Option<&TruthMsg>, fill: impl FnOnce(&mut FrameWriter<'_>) -> bool) -> Option<u64> {
        let len = width as usize * height as usize * 3;
        let Ok(mut sample) = self.publisher.loan_slice_uninit(len) else {
            self.dropped += 1;
            self.seq += 1;
            return None;
        };
        let seq = self.seq;
        *sample.user_header_mut() = FrameHeader {
            seq,
            capture_unix_ns: unix_ns(),
            width,
            height,
            pixel_format: PIXEL_RGB8,
            version: FRAMES_VERSION,
            truth_seq: truth.map_or(u64::MAX, |t| t.seq),
            truth_angle_rad: truth.map_or(f64::NAN, |t| t.angle_rad),
        };
        let payload = sample.payload_mut();
        let at = payload.as_ptr();
        let mut writer = FrameWriter::new(payload);
        let wrote = fill(&mut writer);
        // the writer must still be ours: `fill` could have swapped in a
        // full writer over some other buffer
        let ours = writer.as_ptr() == at && writer.len() == len;
        if !wrote {
            // the loan goes back to the pool unsent
            return None;
        }
        if !ours || writer.into_init().is_err() {
            self.incomplete += 1;
            return None;
        }
        // captured = the pixels are complete
        sample.user_header_mut().capture_unix_ns = unix_ns();
        self.seq += 1;
        // SAFETY: `writer` was made over this sample's whole payload (the
        // only `&mut` to it while `fill` ran), is still that writer (same
        // start and length), and `into_init` found it full: every byte of the
        // payload was written with an initialised `u8` (FrameWriter's invariant).
        let sample = unsafe { sample.assume_init() };
        match sample.send() {
            Ok(_) => {
                self.sent += 1;
                Some(seq)
            }
            Err(_) => {
                self.dropped += 1;
                None
            }
        }
    }
}

/// A received frame: header and pixels, still in shared memory.
pub type Frame = Sample<ipc::Service, [u8], FrameHeader>;

/// The server's (or a benchmark's) end of the frame service.
pub struct FrameSubscriber {
    subscriber: Subscriber<ipc::Service, [u8], FrameHeader>,
    last_seq: Option<u64>,
    /// Frames received.
    pub received: u64,
    /// Frames the camera sent that this subscriber never saw (gaps in `seq`;
    /// includes frames replaced in the buffer and frames skipped by [`FrameSubscriber::latest`]).
    pub lost: u64,
    /// Times the sequence went backwards: the camera process restarted.
    pub restarts: u64,
}

impl FrameSubscriber {
    /// Opens (or creates) the frame service and a subscriber on it.
    pub fn new(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<Self> {
        let service = frame_service(node, cfg)?;
        let subscriber = service.subscriber_builder().buffer_size(cfg.subscriber_buffer).create().map_err(ipc("frame subscriber"))?;
        Ok(Self { subscriber, last_seq: None, received: 0, lost: 0, restarts: 0 })
    }

    fn count(&mut self, h: &FrameHeader) {
        self.received += 1;
        match self.last_seq {
            Some(last) if h.seq > last => self.lost += h.seq - last - 1,
            Some(_) => self.restarts += 1,
            None => {}
        }
        self.last_seq = Some(h.seq);
    }

    /// The next frame in order, if one is waiting.
    #[expect(clippy::should_implement_trait, reason = "fallible (`Result<Option<Frame>>`): not an `Iterator`")]
    pub fn next(&mut self) -> anyhow::Result<Option<Frame>> {
        let frame = self.subscriber.receive().map_err(ipc("receive frame"))?;
        if let Some(f) = &frame {
            let h = *f.user_header();
            self.count(&h);
        }
        Ok(frame)
    }

    /// The newest frame waiting, releasing older ones unread.
    pub fn latest(&mut self) -> anyhow::Result<Option<Frame>> {
        let mut newest = None;
        while let Some(f) = self.subscriber.receive().map_err(ipc("receive frame"))? {
            // the older one goes back to the pool unread
            newest = Some(f);
        }
        if let Some(f) = &newest {
            let h = *f.user_header();
            self.count(&h);
        }
        Ok(newest)
    }
}

/// The server's end of the truth service.
pub struct TruthPublisher {
    publisher: Publisher<ipc::Service, TruthMsg, ()>,
}

impl TruthPublisher {
    /// Opens (or creates) the truth service and a publisher on it.
    pub fn new(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<Self> {
        let publisher =
            truth_service(node, cfg)?.publisher_builder().backpressure_strategy(BackpressureStrategy::DiscardData).create().map_err(ipc("truth publisher"))?;
        Ok(Self { publisher })
    }

    /// Sends one truth sample (a copy of 24 bytes).
    pub fn publish(&self, truth: TruthMsg) -> anyhow::Result<()> {
        self.publisher.send_copy(truth).map(|_| ()).map_err(ipc("send truth"))
    }
}

/// The camera's end of the truth service.
pub struct TruthSubscriber {
    subscriber: Subscriber<ipc::Service, TruthMsg, ()>,
}

impl TruthSubscriber {
    /// Opens (or creates) the truth service and a subscriber on it.
    pub fn new(node: &Node<ipc::Service>, cfg: &FramesConfig) -> anyhow::Result<Self> {
        let subscriber = truth_service(node, cfg)?.subscriber_builder().create().map_err(ipc("truth subscriber"))?;
        Ok(Self { subscriber })
    }

    /// The newest truth waiting, if any.
    pub fn latest(&self) -> anyhow::Result<Option<TruthMsg>> {
        let mut newest = None;
        while let Some(s) = self.subscriber.receive().map_err(ipc("receive truth"))? {
            newest = Some(*s.payload());
        }
        Ok(newest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unique_cfg(tag: &str) -> FramesConfig {
        FramesConfig { prefix: format!("fingerlab-test/{tag}-{}-{}", std::process::id(), unix_ns()), ..FramesConfig::for_rig("x") }
    }

    #[test]
    fn a_frame_crosses_in_place_with_its_header() {
        let cfg = unique_cfg("frame");
        let node = node("link-test").unwrap();
        let mut sub = FrameSubscriber::new(&node, &cfg).unwrap();
        let mut publ = FramePublisher::new(&node, &cfg).unwrap();
        let truth = TruthMsg { seq: 7, angle_rad: 0.5, unix_ns: 1 };
        for i in 0..3u8 {
            let seq = publ.publish(4, 2, Some(&truth), |w| {
                (0..24u8).for_each(|k| w.push(i.wrapping_mul(10).wrapping_add(k)));
                true
            });
            assert_eq!(seq, Some(i as u64));
        }
        // buffer 2 with safe overflow: frame 0 was replaced, newest is 2
        let f = sub.latest().unwrap().expect("a frame");
        let h = *f.user_header();
        assert_eq!((h.seq, h.width, h.height, h.truth_seq, h.truth_angle_rad), (2, 4, 2, 7, 0.5));
        assert_eq!(f.payload().len(), 24);
        assert_eq!(f.payload()[5], 25);
        assert_eq!(sub.lost, 0, "first frame seen sets the origin");
        drop(f);
        publ.publish(4, 2, None, |w| {
            w.fill(1);
            true
        });
        publ.publish(4, 2, None, |w| {
            w.fill(1);
            true
        });
        let _ = sub.next().unwrap().expect("frame 3");
        let _ = sub.next().unwrap().expect("frame 4");
        assert!(sub.next().unwrap().is_none());
        assert_eq!((sub.received, sub.lost), (3, 0));
        // a gap
        publ.publish(4, 2, None, |w| {
            w.fill(1);
            true
        });
        publ.publish(4, 2, None, |w| {
            w.fill(1);
            true
        });
        let _ = sub.latest().unwrap().expect("frame 6");
        assert_eq!(sub.lost, 1);
        // a source that did not write sends nothing and loses no number
        assert_eq!(publ.publish(4, 2, None, |_| false), None);
        publ.publish(4, 2, None, |w| {
            w.fill(1);
            true
        });
        let f = sub.latest().unwrap().expect("frame 7");
        assert_eq!((f.user_header().seq, sub.lost), (7, 1));
        drop(f);
    }

    #[test]
    fn a_frame_not_completely_written_is_never_sent() {
        let cfg = unique_cfg("incomplete");
        let node = node("incomplete-test").unwrap();
        let mut sub = FrameSubscriber::new(&node, &cfg).unwrap();
        let mut publ = FramePublisher::new(&node, &cfg).unwrap();
        // a source that claims a frame but wrote all but the last byte
        assert_eq!(publ.publish(4, 2, None, |w| w.extend_from_slice(&[5; 23]) == 23), None);
        assert_eq!((publ.sent, publ.incomplete), (0, 1));
        // a source that swaps in a full writer over another buffer
        let seq = publ.publish(4, 2, None, |w| {
            // (`'static`: the only buffer a filler can name for any sample's lifetime)
            let mut full = FrameWriter::over(Box::leak(vec![0u8; 24].into_boxed_slice()));
            full.fill(9);
            std::mem::swap(w, &mut full);
            true
        });
        assert_eq!((seq, publ.sent, publ.incomplete), (None, 0, 2));
        assert!(sub.next().unwrap().is_none(), "nothing reached the subscriber");
        // and the next whole frame takes the next number: none was lost
        assert_eq!(
            publ.publish(4, 2, None, |w| {
                w.fill(3);
                true
            }),
            Some(0)
        );
        let f = sub.next().unwrap().expect("the whole frame");
        assert_eq!(f.payload(), &[3; 24]);
    }

    #[test]
    fn a_subscriber_that_never_reads_blocks_nothing_and_sees_the_losses() {
        let cfg = unique_cfg("slow");
        let node = node("slow-test").unwrap();
        let mut sub = FrameSubscriber::new(&node, &cfg).unwrap();
        let mut publ = FramePublisher::new(&node, &cfg).unwrap();
        let t0 = std::time::Instant::now();
        for _ in 0..200 {
            assert!(
                publ.publish(640, 480, None, |w| {
                    w.fill(7);
                    true
                })
                .is_some(),
                "the pool never runs dry"
            );
        }
        assert!(t0.elapsed() < std::time::Duration::from_secs(5));
        assert_eq!((publ.sent, publ.dropped), (200, 0));
        // the two newest are buffered; the reader knows how many it missed once it reads on
        let _ = sub.next().unwrap().expect("frame 198");
        let _ = sub.next().unwrap().expect("frame 199");
        publ.publish(640, 480, None, |w| {
            w.fill(7);
            true
        });
        let f = sub.next().unwrap().expect("frame 200");
        assert_eq!(f.user_header().seq, 200);
        assert_eq!(sub.lost, 0, "counted from the first frame seen");
    }

    #[test]
    fn truth_arrives_newest_first() {
        let cfg = unique_cfg("truth");
        let node = node("truth-test").unwrap();
        let publ = TruthPublisher::new(&node, &cfg).unwrap();
        let sub = TruthSubscriber::new(&node, &cfg).unwrap();
        publ.publish(TruthMsg { seq: 1, angle_rad: 0.1, unix_ns: 0 }).unwrap();
        publ.publish(TruthMsg { seq: 2, angle_rad: 0.2, unix_ns: 0 }).unwrap();
        assert_eq!(sub.latest().unwrap().map(|t| t.seq), Some(2));
        assert_eq!(sub.latest().unwrap(), None);
    }
}
