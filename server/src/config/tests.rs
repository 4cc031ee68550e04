//! The configuration's defaults, checks and spelling in TOML (a test
//! module: `#[cfg(test)] mod tests` in mod.rs).

use super::*;

#[test]
fn deploy_twin_toml_mirrors_the_defaults() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/twin.toml");
    let loaded = ServerConfig::load(&path).unwrap();
    assert_eq!(loaded, ServerConfig::default());
    loaded.check().unwrap();
}

#[test]
fn deploy_serial_toml_shows_the_serial_defaults() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/serial.toml");
    let loaded = ServerConfig::load(&path).unwrap();
    assert_eq!(loaded.backend, BackendKind::Serial);
    assert_eq!(loaded.serial, SerialConfig::default());
    loaded.check().unwrap();
    let mut c = loaded.clone();
    c.serial.vent_timeout_s = 0.15;
    assert!(c.check().unwrap_err().to_string().contains("serial.vent_timeout_s"));
    let mut c = loaded;
    c.serial.scaling.full_scale_kpa = 50.0;
    assert!(c.check().unwrap_err().to_string().contains("u_max_kpa"));
}

#[test]
fn an_unknown_role_is_refused_naming_the_file_the_entry_and_the_roles() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lab.toml");
    let hash = crate::auth::hash_token("secret");
    std::fs::write(
        &path,
        format!(
            "[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{hash}\"\n\n[[tokens]]\nname = \"bob\"\nrole = \"superuser\"\nsha256 = \"{hash}\"\n"
        ),
    )
    .unwrap();
    let e = ServerConfig::load(&path).unwrap_err().to_string();
    for part in [path.display().to_string().as_str(), "line 8", "role = \"superuser\"", "viewer", "operator", "admin"] {
        assert!(e.contains(part), "'{part}' missing from: {e}");
    }
}

#[test]
#[expect(clippy::field_reassign_with_default, reason = "each case is the default with one field spoilt")]
fn bad_configs_are_refused() {
    let mut c = ServerConfig::default();
    c.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
    assert!(c.check().unwrap_err().to_string().contains("loopback"));
    let mut c = ServerConfig::default();
    c.http.listen = "0.0.0.0:8080".into();
    assert!(c.check().unwrap_err().to_string().contains("loopback"));
    c.http.listen = "8080".into();
    assert!(c.check().unwrap_err().to_string().contains("host:port"));
    let mut c = ServerConfig::default();
    c.http.cors_origins = vec!["*".into()];
    assert!(c.check().is_err());
    let mut c = ServerConfig::default();
    c.rate_hz = 0.0;
    assert!(c.check().is_err());
    let mut c = ServerConfig::default();
    c.gains.kp = Some(2.0);
    assert!(c.check().unwrap_err().to_string().contains("Kp"));
    assert!(toml::from_str::<ServerConfig>("nonsense = 1").is_err());
    // words that are not one of the choices are refused when the file is read, naming the choices
    for (text, choices) in [("backend = \"usb\"", "`twin`"), ("measurement = \"laser\"", "`camera`"), ("[zenoh]\nmode = \"router\"", "`peer`")] {
        let e = toml::from_str::<ServerConfig>(text).unwrap_err().to_string();
        assert!(e.contains("unknown variant") && e.contains(choices), "{text}: {e}");
    }
}

#[test]
#[expect(clippy::field_reassign_with_default, reason = "each case is the default with one field changed")]
fn zenoh_beyond_loopback_needs_tls_or_insecure() {
    let dir = tempfile::tempdir().unwrap();
    let file = |n: &str| {
        let p = dir.path().join(n);
        std::fs::write(&p, "x").unwrap();
        p
    };
    let tls = ZenohTls { ca: file("ca.pem"), cert: file("finger1.pem"), key: file("finger1.key") };
    let mut c = ServerConfig::default();
    c.tokens = vec![TokenConfig { name: "ada".into(), role: fingerlab_proto::Role::Operator, sha256: "0".repeat(64) }];
    c.check().unwrap();
    c.zenoh.mode = ZenohMode::Client;
    c.zenoh.listen = vec![];
    c.zenoh.connect = vec!["tcp/10.0.0.1:7447".into()];
    assert!(c.check().unwrap_err().to_string().contains("tls/"));
    c.zenoh.connect = vec!["tls/10.0.0.1:7447".into()];
    assert!(c.check().unwrap_err().to_string().contains("[zenoh.tls]"), "tls/ without the files");
    c.zenoh.tls = Some(tls.clone());
    c.check().unwrap();
    c.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
    assert!(c.check().is_err(), "a plain listener beside a TLS connection");
    c.zenoh.insecure = true;
    c.check().unwrap();
    c.zenoh.tls = Some(ZenohTls { key: dir.path().join("missing.key"), ..tls });
    assert!(c.check().unwrap_err().to_string().contains("zenoh.tls.key"));
    let parsed: ServerConfig =
        toml::from_str("[zenoh]\nmode = \"client\"\nconnect = [\"tls/10.0.0.1:7447\"]\n[zenoh.tls]\nca = \"a\"\ncert = \"b\"\nkey = \"c\"\n").unwrap();
    assert_eq!(parsed.zenoh.tls.unwrap().cert, PathBuf::from("b"));
}

#[test]
fn http_beyond_loopback_needs_tls_or_insecure() {
    let dir = tempfile::tempdir().unwrap();
    let file = |n: &str| {
        let p = dir.path().join(n);
        std::fs::write(&p, "x").unwrap();
        p
    };
    let tls = HttpTls { cert: file("twin.pem"), key: file("twin.key") };
    let mut c = ServerConfig::default();
    // loopback in clear, as always
    c.check().unwrap();
    assert_eq!(c.http.insecure_warning(), None);
    c.tokens = vec![TokenConfig { name: "ada".into(), role: fingerlab_proto::Role::Operator, sha256: "0".repeat(64) }];
    c.http.listen = "0.0.0.0:8443".into();
    let e = c.check().unwrap_err().to_string();
    assert!(e.contains("http.listen '0.0.0.0:8443' is beyond loopback") && e.contains("[http.tls]") && e.contains("http.insecure = true"), "{e}");
    c.http.tls = Some(tls.clone());
    c.check().unwrap();
    assert_eq!(c.http.insecure_warning(), None);
    // the files must be there, named by their field
    c.http.tls = Some(HttpTls { cert: dir.path().join("missing.pem"), ..tls.clone() });
    let e = c.check().unwrap_err().to_string();
    assert!(e.contains("http.tls.cert") && e.contains("missing.pem"), "{e}");
    c.http.tls = Some(HttpTls { key: dir.path().to_path_buf(), ..tls.clone() });
    assert!(c.check().unwrap_err().to_string().contains("http.tls.key"), "a folder is not a key file");
    // insecure: accepted, and warned about
    c.http.tls = None;
    c.http.insecure = true;
    c.check().unwrap();
    let w = c.http.insecure_warning().expect("a warning");
    assert!(w.starts_with("WARNING: http.insecure = true") && w.contains("0.0.0.0:8443") && w.contains("in clear"), "{w}");
    // without tokens the server stays on loopback, TLS or not
    c.tokens.clear();
    c.http.tls = Some(tls);
    assert!(c.check().unwrap_err().to_string().contains("no tokens are configured"));
    // the table as a file spells it; a field it does not know is refused
    let parsed: ServerConfig = toml::from_str("[http]\nlisten = \"0.0.0.0:8443\"\n[http.tls]\ncert = \"a.pem\"\nkey = \"a.key\"\n").unwrap();
    assert_eq!(parsed.http.tls, Some(HttpTls { cert: "a.pem".into(), key: "a.key".into() }));
    assert!(!parsed.http.insecure);
    let e = toml::from_str::<ServerConfig>("[http.tls]\ncert = \"a\"\nkey = \"b\"\nca = \"c\"\n").unwrap_err().to_string();
    assert!(e.contains("unknown field `ca`"), "{e}");
}

#[test]
fn realtime_priority_is_auto_a_level_or_off() {
    use crate::rt::Priority;
    let p = |t: &str| toml::from_str::<ServerConfig>(&format!("[realtime]\npriority = {t}\n")).map(|c| c.realtime.priority);
    assert_eq!(ServerConfig::default().realtime.priority, Priority::Auto);
    assert_eq!(p("\"auto\"").unwrap(), Priority::Auto);
    assert_eq!(p("0").unwrap(), Priority::Fixed(0));
    assert_eq!(p("50").unwrap(), Priority::Fixed(50));
    for bad in ["100", "-1", "\"max\"", "true"] {
        let e = p(bad).unwrap_err().to_string();
        assert!(e.contains("\"auto\", 0") && e.contains("1-99"), "{bad}: {e}");
    }
    let c = ServerConfig { realtime: RealtimeConfig { spin_us: 40_000, ..RealtimeConfig::default() }, ..ServerConfig::default() };
    assert!(c.check().unwrap_err().to_string().contains("spin_us"));
}

#[test]
fn the_deadline_watchdog_takes_time_and_old_files_still_load() {
    let c = ServerConfig::default();
    assert_eq!(c.safety.max_stale_command(), std::time::Duration::from_millis(100));
    let mut bad = c.clone();
    bad.safety.max_stale_command_ms = 0.5;
    assert!(bad.check().unwrap_err().to_string().contains("max_stale_command_ms"));
    let old: ServerConfig = toml::from_str("[safety]\ndeadline_miss_periods = 3\n").unwrap();
    old.check().unwrap();
    assert!(old.safety.deprecation_warning().unwrap().contains("max_stale_command_ms"));
    assert_eq!(c.safety.deprecation_warning(), None);
    let mut bad = c;
    bad.camera.start_timeout_s = 0.0;
    assert!(bad.check().unwrap_err().to_string().contains("camera.start_timeout_s"));
}

#[test]
fn loopback_endpoints() {
    assert!(is_loopback_endpoint("tcp/127.0.0.1:7447"));
    assert!(is_loopback_endpoint("tcp/[::1]:7447"));
    assert!(is_loopback_endpoint("tcp/localhost:7447"));
    assert!(is_loopback_endpoint("127.0.0.1:8080"));
    assert!(!is_loopback_endpoint("tcp/0.0.0.0:7447"));
    assert!(!is_loopback_endpoint("tcp/192.168.1.2:7447"));
}
