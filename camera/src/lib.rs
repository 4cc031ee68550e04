//! `fingerlab-camera`: the camera side of the rig. Frame sources behind one
//! shape (a frame is `width x height` RGB bytes written into a buffer the
//! caller owns — shared memory, later); today the synthetic renderer of the
//! twin ([`render`]). The iceoryx2 link to the server, image replay and V4L2
//! come next (issue: camera process and zero-copy frame link).

#![warn(missing_docs)]

pub mod link;
pub mod render;
