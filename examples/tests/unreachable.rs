//! The example fails clearly when no rig is there (and so is built by `cargo test`,
//! which the end-to-end tests in `tests/` rely on).

#[test]
fn no_rig_gives_a_clear_error() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_upload_and_run")).args([format!("tcp/127.0.0.1:{port}"), "twin".into()]).output().unwrap();
    assert!(!out.status.success());
    assert!(!out.stderr.is_empty(), "says why");
}
