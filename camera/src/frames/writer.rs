//! [`FrameWriter`]: how a frame source writes pixels into memory that may
//! not be initialised yet (a sample loaned from iceoryx2's shared memory)
//! without any way for safe code to make the frame be sent half written.
//!
//! The writer is a cursor over the buffer: bytes are appended in order, so
//! the bytes before the cursor are exactly the ones written, and the frame is
//! complete when the cursor reaches the end. Nothing hands out the
//! uninitialised buffer itself, so a source cannot skip a byte and still
//! claim a whole frame; [`FrameWriter::into_init`] gives the initialised
//! bytes only when every one was written. The publisher
//! ([`crate::frames::FramePublisher::publish`]) sends a sample only then.
//!
//! This module needs no shared memory, so its tests also run under Miri
//! (`cargo +nightly miri test -p fingerlab-camera --lib frames::writer`).

use std::mem::MaybeUninit;

/// An append-only writer over a frame buffer. Invariant: `buf[..filled]`
/// is initialised, and `filled <= buf.len()`.
///
/// Writing past the end panics (a source that writes more than its frame
/// is a bug, as indexing past a slice is); writing less leaves the frame
/// incomplete, and an incomplete frame is never sent.
pub struct FrameWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    filled: usize,
}

impl std::fmt::Debug for FrameWriter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameWriter").field("len", &self.buf.len()).field("filled", &self.filled).finish()
    }
}

/// The frame was not completely written: `filled` of `len` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("frames.incomplete: the source wrote {filled} of the frame's {len} bytes")]
pub struct Incomplete {
    /// Bytes written.
    pub filled: usize,
    /// Bytes of the frame.
    pub len: usize,
}

impl<'a> FrameWriter<'a> {
    /// A writer over possibly uninitialised memory, nothing written yet.
    pub fn new(buf: &'a mut [MaybeUninit<u8>]) -> Self {
        Self { buf, filled: 0 }
    }

    /// A writer over an initialised buffer (an ordinary `Vec<u8>`), nothing
    /// written yet: the same code renders into a `Vec` and into shared memory.
    pub fn over(buf: &'a mut [u8]) -> Self {
        let len = buf.len();
        // SAFETY: `MaybeUninit<u8>` has the size, alignment and validity of
        // `u8` with more values allowed, so the cast itself is sound. What
        // would not be is storing an uninitialised byte through it, as the
        // caller's `&mut [u8]` must stay initialised once this borrow ends:
        // the writer only ever stores initialised `u8` values (`push_*`,
        // `extend_from_slice`, `fill`) and hands the slice to nobody.
        let buf = unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr().cast::<MaybeUninit<u8>>(), len) };
        Self { buf, filled: 0 }
    }

    /// Bytes of the whole frame.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// The frame has no bytes (a zero-sized frame).
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Bytes written so far.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// Bytes still to write.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.filled
    }

    /// Every byte is written.
    pub fn is_full(&self) -> bool {
        self.filled == self.buf.len()
    }

    /// Where the buffer starts: the publisher checks that the writer it gets
    /// back is still the one over its sample (a filler could swap in another).
    pub(crate) fn as_ptr(&self) -> *const MaybeUninit<u8> {
        self.buf.as_ptr()
    }

    /// Appends one RGB pixel.
    ///
    /// # Panics
    /// If fewer than 3 bytes remain.
    #[inline]
    pub fn push_rgb(&mut self, px: [u8; 3]) {
        let at = self.filled;
        let Some(dst) = self.buf.get_mut(at..at + 3) else {
            panic!("FrameWriter: a pixel written past the frame's {} bytes", self.buf.len());
        };
        dst[0].write(px[0]);
        dst[1].write(px[1]);
        dst[2].write(px[2]);
        self.filled = at + 3;
    }

    /// Appends one byte.
    ///
    /// # Panics
    /// If the frame is full.
    #[inline]
    pub fn push(&mut self, b: u8) {
        let Some(dst) = self.buf.get_mut(self.filled) else {
            panic!("FrameWriter: a byte written past the frame's {} bytes", self.buf.len());
        };
        dst.write(b);
        self.filled += 1;
    }

    /// Appends as much of `src` as fits; returns how many bytes it took.
    pub fn extend_from_slice(&mut self, src: &[u8]) -> usize {
        let n = src.len().min(self.remaining());
        let dst = &mut self.buf[self.filled..self.filled + n];
        for (d, &s) in dst.iter_mut().zip(&src[..n]) {
            d.write(s);
        }
        self.filled += n;
        n
    }

    /// Writes `b` into every byte still unwritten.
    pub fn fill(&mut self, b: u8) {
        for d in &mut self.buf[self.filled..] {
            d.write(b);
        }
        self.filled = self.buf.len();
    }

    /// The written frame, if every byte was written.
    pub fn into_init(self) -> Result<&'a mut [u8], Incomplete> {
        if !self.is_full() {
            return Err(Incomplete { filled: self.filled, len: self.buf.len() });
        }
        let len = self.buf.len();
        // SAFETY: `filled == len` and, by the type's invariant, `buf[..filled]`
        // is initialised: every byte is. `MaybeUninit<u8>` and `u8` have the
        // same layout, and the borrow `'a` moves into the result.
        Ok(unsafe { std::slice::from_raw_parts_mut(self.buf.as_mut_ptr().cast::<u8>(), len) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_is_whole_only_when_every_byte_was_written() {
        let mut mem = [MaybeUninit::<u8>::uninit(); 7];
        let mut w = FrameWriter::new(&mut mem);
        assert_eq!((w.len(), w.filled(), w.remaining(), w.is_full()), (7, 0, 7, false));
        w.push_rgb([1, 2, 3]);
        w.push(4);
        assert_eq!(w.extend_from_slice(&[5, 6, 7, 8, 9]), 3, "takes what fits");
        assert!(w.is_full());
        assert_eq!(w.into_init().unwrap(), &[1, 2, 3, 4, 5, 6, 7]);

        let mut mem = [MaybeUninit::<u8>::uninit(); 6];
        let mut w = FrameWriter::new(&mut mem);
        w.push_rgb([9, 9, 9]);
        assert_eq!(w.into_init(), Err(Incomplete { filled: 3, len: 6 }), "half a frame is not a frame");

        let mut mem = [MaybeUninit::<u8>::uninit(); 5];
        let mut w = FrameWriter::new(&mut mem);
        w.push(1);
        w.fill(0xAB);
        assert_eq!(w.into_init().unwrap(), &[1, 0xAB, 0xAB, 0xAB, 0xAB]);

        let mut empty: [MaybeUninit<u8>; 0] = [];
        assert_eq!(FrameWriter::new(&mut empty).into_init().unwrap(), &[] as &[u8]);
    }

    #[test]
    fn over_an_initialised_buffer_it_writes_in_place() {
        let mut v = vec![0xEEu8; 6];
        let mut w = FrameWriter::over(&mut v);
        w.push_rgb([1, 2, 3]);
        assert!(w.into_init().is_err());
        // the unwritten half keeps its old bytes: still initialised memory
        assert_eq!(v, [1, 2, 3, 0xEE, 0xEE, 0xEE]);
    }

    #[test]
    #[should_panic(expected = "past the frame")]
    fn a_pixel_past_the_end_panics() {
        let mut mem = [MaybeUninit::<u8>::uninit(); 4];
        let mut w = FrameWriter::new(&mut mem);
        w.push_rgb([1, 2, 3]);
        w.push_rgb([4, 5, 6]);
    }

    #[test]
    #[should_panic(expected = "past the frame")]
    fn a_byte_past_the_end_panics() {
        let mut mem = [MaybeUninit::<u8>::uninit(); 1];
        let mut w = FrameWriter::new(&mut mem);
        w.push(1);
        w.push(2);
    }
}
