//! `fingerlab-camera`: the camera side of the rig (docs/ARCHITECTURE.md, Processes).
//! Frame sources behind one trait ([`source`]): the synthetic renderer of the
//! twin ([`render`]), image replay, and a V4L2 device behind the `v4l2`
//! feature; the iceoryx2 frame transport to the server ([`frames`]); and the camera
//! process that joins them ([`process`]).

#![warn(missing_docs)]

pub mod frames;
pub mod process;
pub mod render;
pub mod source;
#[cfg(feature = "v4l2")]
pub mod v4l2;
pub mod yuyv;
