//! `fingerlab-server`: the owner of one rig. A thin imperative shell around
//! `fingerlab-control`:
//!
//! - [`rt_loop`]: the control loop on its own thread (absolute deadlines, no
//!   locks, no allocation, no I/O), measure - decide - act - hand on, the
//!   step itself a plain function ([`rt_loop::step`]);
//! - [`telemetry`]: the hub every step leaves the loop through, to the zenoh
//!   publisher, the HTTP stream and the recorder;
//! - [`backend`]: the plant behind a trait (the digital twin, or the rig's
//!   board over [`serial`]);
//! - [`camera`] and [`vision`]: frames from the camera process over iceoryx2,
//!   the markers found and the angle measured; [`child`]: a helper process
//!   started, watched and restarted;
//! - [`supervisor`]: clamp, slew limit, watchdogs, emergency stop; [`trip`]: why the safe state was entered;
//! - [`recorder`] and [`runs`]: every run to disk and back; [`snapshots`]: the seconds before a trip;
//! - [`handler`]: the one command handler all adapters call (rights, lease,
//!   validation, change);
//! - [`zenoh_adapter`]: streams, queryables and liveliness over zenoh;
//! - [`http`]: REST, WebSocket stream, metrics, OpenAPI and the dashboard over HTTP;
//! - [`config`]: the typed configuration and its defaults; [`auth`]: tokens;
//!   [`lab_certs`]: a test lab's CA, certificates and router configuration.

#![warn(missing_docs)]

pub mod audit;
pub mod auth;
pub mod backend;
pub mod camera;
pub mod child;
pub mod config;
pub mod gateway;
pub mod handler;
pub mod histogram;
pub mod http;
pub mod lab_certs;
pub mod recorder;
pub mod rt;
pub mod rt_loop;
pub mod runs;
pub mod serial;
pub mod server;
pub mod snapshots;
pub mod supervisor;
pub mod telemetry;
pub mod trip;
pub mod vision;
pub mod zenoh_adapter;
