//! The end-to-end tests of fingerlab, one binary (issue 24: each test
//! binary links zenoh, axum and iceoryx2, so one link instead of 25).
//! One module per subject; the helpers they share are `fingerlab_tests`.

mod audit;
mod busy_machine;
mod camera_loop;
mod cli_http;
mod cli_remote;
mod command_proof;
mod dashboard_server;
mod deploy_files;
mod examples;
mod firmware_avr;
mod gateway;
mod http_api;
mod https;
mod identity;
mod lab_faults;
mod lab_netns;
mod lab_replay;
mod lab_sites;
mod recording;
mod replay;
mod safety_faults;
mod serial_backend;
mod server_commands;
mod server_lifecycle;
mod server_run;
mod sessions;
mod vision_accuracy;
