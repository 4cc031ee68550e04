//! The deployment files hold together without a container engine or a
//! systemd host: every rig configuration in deploy/ and every ```toml snippet
//! of docs/DEPLOY.md loads with the server's own loader and passes its start
//! checks; deploy/gateway.toml has the gateway's shape; the zenoh router
//! configurations are ones zenoh reads, with one access control for the whole
//! lab; deploy/compose.yaml parses, mounts files that exist (or that its
//! lab-certs command writes) and gives each process the files its
//! configuration names; every repository path that compose, the Containerfile
//! and the systemd units name exists.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use fingerlab_server::config::{HttpConfig, ServerConfig, ZenohConfig};
use fingerlab_server::lab_certs::LabCertsArgs;
use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The TLS files a configuration names: the host's, never the repository's.
fn tls_files(cfg: &toml::Table) -> Vec<String> {
    let tls = cfg.get("zenoh").and_then(|z| z.get("tls")).into_iter().chain(cfg.get("http").and_then(|h| h.get("tls")));
    tls.flat_map(|t| t.as_table().into_iter().flat_map(|t| t.values().filter_map(|v| v.as_str().map(String::from)))).collect()
}

/// Loads a rig's configuration with the server's loader and checks it as the
/// server does at start, its TLS files (zenoh's and HTTP's) replaced by
/// empty ones that exist.
fn check_rig(text: &str, what: &str) -> ServerConfig {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(&path, text).unwrap();
    let mut cfg = ServerConfig::load(&path).unwrap_or_else(|e| panic!("{what}: {e}"));
    if let Some(tls) = &mut cfg.zenoh.tls {
        for (i, f) in [&mut tls.ca, &mut tls.cert, &mut tls.key].into_iter().enumerate() {
            let stand_in = dir.path().join(format!("tls{i}.pem"));
            std::fs::write(&stand_in, "").unwrap();
            *f = stand_in;
        }
    }
    if let Some(tls) = &mut cfg.http.tls {
        for (i, f) in [&mut tls.cert, &mut tls.key].into_iter().enumerate() {
            let stand_in = dir.path().join(format!("http-tls{i}.pem"));
            std::fs::write(&stand_in, "").unwrap();
            *f = stand_in;
        }
    }
    cfg.check().unwrap_or_else(|e| panic!("{what}: {e}"));
    cfg
}

/// The gateway's configuration (`fingerlab-server gateway --config`):
/// `[zenoh]` as a rig's, in client or peer mode, with `connect` and no
/// `listen`; `[http]` as a rig's, with `[http.tls]` `cert` and `key`;
/// `[gateway]` with `name` and `query_timeout_s`; nothing else.
fn check_gateway(text: &str, what: &str) -> toml::Table {
    let t: toml::Table = toml::from_str(text).unwrap_or_else(|e| panic!("{what}: {e}"));
    let keys: BTreeSet<&str> = t.keys().map(String::as_str).collect();
    assert_eq!(keys, BTreeSet::from(["zenoh", "http", "gateway"]), "{what}: the gateway's tables");

    let zenoh = t["zenoh"].as_table().unwrap_or_else(|| panic!("{what}: [zenoh] is a table"));
    assert!(!zenoh.contains_key("listen"), "{what}: a gateway listens on no zenoh endpoint");
    assert!(matches!(zenoh.get("mode").and_then(|m| m.as_str()), Some("client" | "peer")), "{what}: zenoh.mode is client or peer");
    let connect = zenoh.get("connect").and_then(|c| c.as_array()).unwrap_or_else(|| panic!("{what}: zenoh.connect is required"));
    assert!(!connect.is_empty(), "{what}: zenoh.connect names the router");
    let z: ZenohConfig = zenoh.clone().try_into().unwrap_or_else(|e| panic!("{what}: [zenoh] as the server reads it: {e}"));
    assert!(z.connect.iter().all(|ep| ep.starts_with("tls/")) && z.tls.is_some() && !z.insecure, "{what}: mutual TLS to the router");

    let mut http = t["http"].as_table().unwrap_or_else(|| panic!("{what}: [http] is a table")).clone();
    if let Some(tls) = http.remove("tls") {
        let tls = tls.as_table().unwrap_or_else(|| panic!("{what}: [http.tls] is a table"));
        let keys: BTreeSet<&str> = tls.keys().map(String::as_str).collect();
        assert_eq!(keys, BTreeSet::from(["cert", "key"]), "{what}: [http.tls]");
    }
    let h: HttpConfig = http.try_into().unwrap_or_else(|e| panic!("{what}: [http] as the server reads it: {e}"));
    assert!(h.listen.parse::<std::net::SocketAddr>().is_ok(), "{what}: http.listen is host:port");

    let g = t["gateway"].as_table().unwrap_or_else(|| panic!("{what}: [gateway] is a table"));
    for k in g.keys() {
        assert!(["name", "query_timeout_s"].contains(&k.as_str()), "{what}: unknown field gateway.{k}");
    }
    if let Some(n) = g.get("name") {
        fingerlab_proto::validate::client_name(n.as_str().unwrap_or_else(|| panic!("{what}: gateway.name is a string")))
            .unwrap_or_else(|e| panic!("{what}: gateway.name: {}", e.message));
    }
    if let Some(q) = g.get("query_timeout_s") {
        assert!(q.as_float().is_some_and(|q| q > 0.0 && q.is_finite()), "{what}: gateway.query_timeout_s is a float > 0");
    }
    t
}

/// The ```toml blocks of a Markdown text.
fn toml_snippets(md: &str) -> Vec<String> {
    let mut out = vec![];
    let mut cur: Option<String> = None;
    for line in md.lines() {
        let l = line.trim_start();
        if let Some(s) = cur.as_mut() {
            if l.starts_with("```") {
                out.extend(cur.take());
            } else {
                s.push_str(line);
                s.push('\n');
            }
        } else if l.starts_with("```toml") {
            cur = Some(String::new());
        }
    }
    assert!(cur.is_none(), "an unclosed ```toml block");
    out
}

#[test]
fn every_rig_configuration_and_docs_snippet_loads_with_the_servers_loader() {
    let mut rigs = 0;
    let mut gateways = 0;
    for entry in std::fs::read_dir(root().join("deploy")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            if name == "gateway.toml" {
                check_gateway(&text, &name);
                gateways += 1;
            } else {
                check_rig(&text, &name);
                rigs += 1;
            }
        }
    }
    assert!(rigs >= 4 && gateways == 1, "deploy/: twin, serial, finger1, finger2 and the gateway ({rigs} rigs)");

    let snippets = toml_snippets(&read("docs/DEPLOY.md"));
    let (mut rig_snippets, mut gateway_snippets) = (0, 0);
    for (i, s) in snippets.iter().enumerate() {
        let what = format!("docs/DEPLOY.md, toml block {}", i + 1);
        let t: toml::Table = toml::from_str(s).unwrap_or_else(|e| panic!("{what}: {e}"));
        if t.contains_key("gateway") {
            check_gateway(s, &what);
            gateway_snippets += 1;
        } else {
            check_rig(s, &what);
            rig_snippets += 1;
        }
    }
    assert!(rig_snippets >= 2 && gateway_snippets >= 1, "DEPLOY.md shows rig and gateway configurations ({rig_snippets}, {gateway_snippets})");

    // the lab's rigs: each its own certificate, a client of the router over TLS, no HTTP of its own
    for rig in ["finger1", "finger2"] {
        let cfg = check_rig(&read(&format!("deploy/{rig}.toml")), rig);
        assert_eq!(cfg.rig, rig);
        assert_eq!(cfg.zenoh.listen, Vec::<String>::new(), "{rig} listens on nothing");
        assert_eq!(cfg.zenoh.mode.as_str(), "client");
        let t: toml::Table = toml::from_str(&read(&format!("deploy/{rig}.toml"))).unwrap();
        assert_eq!(t["zenoh"]["tls"]["cert"].as_str(), Some(format!("/etc/fingerlab/certs/{rig}.pem").as_str()), "{rig}: its own identity");
        assert!(!cfg.http.enabled, "{rig}: the gateway is the lab's HTTP entry point");
    }
}

#[test]
fn the_router_configurations_are_zenohs_and_share_one_access_control() {
    let mut acl = None;
    let mut n = 0;
    for entry in std::fs::read_dir(root().join("deploy/zenoh")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        zenoh::Config::from_json5(&text).unwrap_or_else(|e| panic!("{name}: zenoh refuses it: {e}"));
        let v: Value = json5::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        for ep in v["listen"]["endpoints"].as_array().into_iter().flatten().chain(v["connect"]["endpoints"].as_array().into_iter().flatten()) {
            assert!(ep.as_str().is_some_and(|e| e.starts_with("tls/")), "{name}: {ep} is not tls/");
        }
        assert_eq!(v["transport"]["link"]["tls"]["enable_mtls"], Value::Bool(true), "{name}: mutual TLS");
        if v["mode"] == "router" {
            n += 1;
            assert_eq!(v["access_control"]["default_permission"], "deny", "{name}");
            match &acl {
                None => acl = Some(v["access_control"].clone()),
                Some(a) => assert_eq!(a, &v["access_control"], "{name}: every router applies the same rules"),
            }
        }
    }
    assert_eq!(n, 2, "router.json5 and site2.json5");
}

/// What `lab-certs` writes for the command in `comment` (the lines from
/// `fingerlab-server lab-certs`, `\` continuing them): the file names.
fn lab_certs_files(comment: &str) -> BTreeSet<String> {
    let start = comment.find("fingerlab-server lab-certs").expect("a lab-certs command in the comment");
    let mut words = vec![];
    for line in comment[start..].lines() {
        let line = line.trim_start_matches(['#', ' ']).trim_end();
        words.extend(line.trim_end_matches('\\').split_whitespace().map(String::from));
        if !line.ends_with('\\') {
            break;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let mut a = LabCertsArgs {
        out: dir.path().into(),
        rigs: vec![],
        clients: vec![],
        viewers: vec![],
        routers: vec![],
        sans: vec![],
        router_listen: "tls/0.0.0.0:7447".into(),
        router_connect: None,
        days: 365,
    };
    let mut it = words.iter().skip(2);
    while let Some(flag) = it.next() {
        let v = it.next().unwrap_or_else(|| panic!("{flag} without a value")).clone();
        match flag.as_str() {
            "--out" => assert_eq!(v, "deploy/certs", "the certificates go where .gitignore keeps them out"),
            "--rig" => a.rigs.push(v),
            "--client" => a.clients.push(v),
            "--viewer" => a.viewers.push(v),
            "--router" => a.routers.push(v),
            "--san" => a.sans.push(v),
            "--router-listen" => a.router_listen = v,
            "--router-connect" => a.router_connect = Some(v),
            "--days" => a.days = v.parse().unwrap(),
            other => panic!("lab-certs has no flag {other}"),
        }
    }
    if a.routers.is_empty() {
        a.routers.push("router".into());
    }
    let written = fingerlab_server::lab_certs::run(&a).unwrap();
    written.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect()
}

/// A volume `SRC:DST[:ro]`.
fn volume(v: &serde_yaml::Value) -> (String, String) {
    let s = v.as_str().expect("short volume syntax");
    let mut parts = s.split(':');
    let (src, dst) = (parts.next().unwrap().to_string(), parts.next().unwrap_or_else(|| panic!("{s}: SRC:DST")).to_string());
    (src, dst)
}

#[test]
fn the_compose_file_mounts_what_each_process_is_configured_with() {
    let text = read("deploy/compose.yaml");
    let certs = lab_certs_files(&text);
    let mut doc: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    doc.apply_merge().unwrap();
    let services = doc["services"].as_mapping().unwrap();
    let names: BTreeSet<&str> = services.keys().filter_map(|k| k.as_str()).collect();
    assert_eq!(names, BTreeSet::from(["router", "finger1", "finger2", "gateway"]));
    let named_volumes: BTreeSet<&str> = doc["volumes"].as_mapping().map(|m| m.keys().filter_map(|k| k.as_str()).collect()).unwrap_or_default();
    let stages = containerfile_stages();
    let mut published = BTreeSet::new();

    for (name, svc) in services {
        let name = name.as_str().unwrap();
        // hardening, from the shared anchor
        assert_eq!(svc["read_only"], serde_yaml::Value::Bool(true), "{name}: read-only root");
        assert_eq!(svc["cap_drop"][0], "ALL", "{name}: no capabilities");
        assert_eq!(svc["security_opt"][0], "no-new-privileges:true", "{name}");
        if let Some(build) = svc.get("build") {
            assert_eq!(build["context"], "..", "{name}: the repository's root is the context");
            let file = build["dockerfile"].as_str().unwrap();
            assert!(root().join(file).is_file(), "{name}: {file}");
            if let Some(target) = build.get("target").and_then(|t| t.as_str()) {
                assert!(stages.contains(target), "{name}: no stage {target} in deploy/Containerfile");
            }
        }
        let image = svc["image"].as_str().unwrap();
        assert!(image.starts_with("localhost/fingerlab"), "{name}: an image this file builds, not {image}");
        let mut mounted: Vec<(String, String)> = vec![];
        for v in svc["volumes"].as_sequence().into_iter().flatten() {
            let (src, dst) = volume(v);
            if let Some(cert) = src.strip_prefix("./certs/") {
                assert!(certs.contains(cert), "{name}: ./certs/{cert} is not a file its lab-certs command writes ({certs:?})");
                assert!(!cert.starts_with("ca.key"), "{name}: the CA key stays off the lab's hosts");
            } else if let Some(rel) = src.strip_prefix("./") {
                assert!(root().join("deploy").join(rel).is_file(), "{name}: deploy/{rel} does not exist");
            } else {
                assert!(named_volumes.contains(src.as_str()), "{name}: volume {src} is not declared");
            }
            mounted.push((src, dst));
        }
        let source_of = |dst: &str| mounted.iter().find(|(_, d)| d == dst).map(|(s, _)| s.clone());
        let cmd: Vec<&str> = svc["command"].as_sequence().unwrap().iter().filter_map(|c| c.as_str()).collect();
        for p in svc["ports"].as_sequence().into_iter().flatten() {
            let p = p.as_str().unwrap();
            assert!(p.starts_with("127.0.0.1:"), "{name}: {p} is published on loopback only by default");
            published.insert(p.rsplit(':').next().unwrap().to_string());
        }
        let config_of = |flag: &str| -> (String, String) {
            let at = cmd.iter().position(|c| *c == flag).unwrap_or_else(|| panic!("{name}: {flag} in {cmd:?}"));
            let dst = cmd[at + 1].to_string();
            let src = source_of(&dst).unwrap_or_else(|| panic!("{name}: {dst} is not mounted"));
            (read(&format!("deploy/{}", src.trim_start_matches("./"))), dst)
        };
        let tls: Vec<String> = match name {
            "router" => {
                let (text, _) = config_of("-c");
                let v: Value = json5::from_str(&text).unwrap();
                let tls = v["transport"]["link"]["tls"].as_object().unwrap();
                tls.values().filter_map(|f| f.as_str().map(String::from)).collect()
            }
            "gateway" => {
                assert_eq!(cmd[..2], ["fingerlab-server", "gateway"], "{name}");
                let (text, _) = config_of("--config");
                let t = check_gateway(&text, name);
                assert!(t["http"]["listen"].as_str().unwrap().ends_with(":8443"), "{name}: listens where compose publishes");
                tls_files(&t)
            }
            rig => {
                assert_eq!(cmd[..2], ["fingerlab-server", "--config"], "{name}");
                let (text, _) = config_of("--config");
                assert_eq!(check_rig(&text, name).rig, rig, "the service is named after its rig");
                assert!(svc["volumes"].as_sequence().unwrap().iter().any(|v| volume(v).1 == "/var/lib/fingerlab"), "{rig}: its recordings on a volume");
                tls_files(&toml::from_str(&text).unwrap())
            }
        };
        assert!(!tls.is_empty(), "{name}: its TLS files");
        for f in tls {
            assert!(source_of(&f).is_some(), "{name}: its configuration names {f}, which is not mounted");
        }
    }
    assert_eq!(published, BTreeSet::from(["7447".to_string(), "8443".to_string()]), "zenoh over TLS and the gateway's HTTPS, nothing else");
}

/// The stage names of deploy/Containerfile (`FROM ... AS name`).
fn containerfile_stages() -> BTreeSet<String> {
    read("deploy/Containerfile")
        .lines()
        .filter(|l| l.starts_with("FROM "))
        .filter_map(|l| l.split_whitespace().collect::<Vec<_>>().windows(2).find(|w| w[0].eq_ignore_ascii_case("AS")).map(|w| w[1].to_string()))
        .collect()
}

/// The workspace's members and the binaries they build.
fn workspace() -> (Vec<String>, BTreeSet<String>, BTreeSet<String>) {
    let ws: toml::Table = toml::from_str(&read("Cargo.toml")).unwrap();
    let members: Vec<String> = ws["workspace"]["members"].as_array().unwrap().iter().map(|m| m.as_str().unwrap().to_string()).collect();
    let (mut packages, mut bins) = (BTreeSet::new(), BTreeSet::new());
    for m in &members {
        let t: toml::Table = toml::from_str(&read(&format!("{m}/Cargo.toml"))).unwrap();
        let package = t["package"]["name"].as_str().unwrap().to_string();
        if root().join(m).join("src/main.rs").is_file() {
            bins.insert(package.clone());
        }
        for b in t.get("bin").and_then(|b| b.as_array()).into_iter().flatten() {
            bins.insert(b["name"].as_str().unwrap().to_string());
        }
        packages.insert(package);
    }
    (members, packages, bins)
}

#[test]
fn the_containerfile_builds_from_files_that_exist() {
    let text = read("deploy/Containerfile");
    let (members, packages, bins) = workspace();
    let mut copied = BTreeSet::new();
    for line in text.lines().filter(|l| l.starts_with("COPY ")) {
        let words: Vec<&str> = line.split_whitespace().skip(1).collect();
        if words[0].starts_with("--from=") {
            continue;
        }
        let (dst, srcs) = words.split_last().unwrap();
        assert!(!dst.is_empty());
        for s in srcs {
            assert!(root().join(s).exists(), "COPY {s}: not in the repository");
            copied.insert(s.trim_end_matches('/').to_string());
        }
    }
    for m in &members {
        assert!(copied.contains(m), "workspace member {m} is not copied: cargo needs every member");
    }
    let build = text.lines().find(|l| l.contains("cargo build")).expect("a cargo build");
    let words: Vec<&str> = build.split_whitespace().collect();
    let built: Vec<&str> = words.windows(2).filter(|w| w[0] == "-p").map(|w| w[1]).collect();
    assert!(!built.is_empty() && built.iter().all(|p| packages.contains(*p)), "{build}: packages of the workspace");
    for line in text.lines().filter(|l| l.contains("target/release/")) {
        for w in line.split_whitespace().filter_map(|w| w.strip_prefix("target/release/")) {
            assert!(bins.contains(w), "{w} is not a binary of the workspace ({bins:?})");
        }
    }
    // the runtime image (the last stage) and zenohd's run as a user of their own
    for stage in text.split("\nFROM ").skip(1) {
        if stage.contains(" AS web") || stage.contains("-build") || stage.contains(" AS build") {
            continue;
        }
        let user = stage.lines().rev().find_map(|l| l.strip_prefix("USER ")).unwrap_or_else(|| panic!("no USER in stage {}", stage.lines().next().unwrap()));
        assert!(!user.starts_with("root") && !user.starts_with('0'), "stage {} runs as {user}", stage.lines().next().unwrap());
    }
    let ignore = read(".dockerignore");
    for p in ["target/", "deploy/certs/", "web/node_modules/", ".git/"] {
        assert!(ignore.lines().any(|l| l == p), ".dockerignore keeps {p} out of the build context");
    }
}

/// The repository paths a text names (`deploy/...`, `docs/...`, ...),
/// outside what is built or generated.
fn repo_paths(text: &str) -> Vec<String> {
    let tops = ["deploy/", "docs/", "scripts/", "server/", "tests/", "web/"];
    text.split(|c: char| c.is_whitespace() || "()'\",;`=<>[]".contains(c))
        .map(|w| w.trim_end_matches(['.', ':']))
        .filter(|w| tops.iter().any(|t| w.starts_with(t)))
        .filter(|w| !w.starts_with("web/dist") && !w.starts_with("deploy/certs") && !w.starts_with("web/node_modules"))
        .map(String::from)
        .collect()
}

#[test]
fn every_repository_path_the_deployment_files_name_exists() {
    let mut seen = 0;
    for f in ["deploy/compose.yaml", "deploy/Containerfile", "deploy/zenohd.service", "deploy/fingerlab-gateway.service", "deploy/fingerlab-server.service"] {
        for p in repo_paths(&read(f)) {
            assert!(root().join(&p).exists(), "{f} names {p}, which is not in the repository");
            seen += 1;
        }
    }
    assert!(seen > 10, "only {seen} paths found: the scan is broken");

    // the units: the binaries a host installs, hardened, and the files docs/DEPLOY.md puts there
    let deploy_md = read("docs/DEPLOY.md");
    let (_, _, bins) = workspace();
    for (unit, config) in [("deploy/zenohd.service", "/etc/fingerlab/certs/router.json5"), ("deploy/fingerlab-gateway.service", "/etc/fingerlab/gateway.toml")]
    {
        let text = read(unit);
        let keys: Vec<(&str, &str)> = text.lines().filter(|l| !l.starts_with('#')).filter_map(|l| l.split_once('=')).collect();
        let get = |k: &str| keys.iter().find(|(kk, _)| *kk == k).map(|(_, v)| *v);
        let exec = get("ExecStart").unwrap_or_else(|| panic!("{unit}: ExecStart"));
        let program = exec.split_whitespace().next().unwrap();
        let name = program.strip_prefix("/usr/local/bin/").unwrap_or_else(|| panic!("{unit}: {program}"));
        assert!(name == "zenohd" || bins.contains(name), "{unit}: {name} is neither zenohd nor a binary of the workspace");
        assert!(exec.contains(config), "{unit}: {exec} reads {config}");
        assert!(deploy_md.contains(config), "docs/DEPLOY.md says where {config} comes from");
        for (k, v) in
            [("NoNewPrivileges", "yes"), ("ProtectSystem", "strict"), ("ProtectHome", "yes"), ("PrivateDevices", "yes"), ("CapabilityBoundingSet", "")]
        {
            assert_eq!(get(k), Some(v), "{unit}: {k}={v}");
        }
        assert_eq!(get("User"), Some("fingerlab"), "{unit}: not root");
        assert!(deploy_md.contains(unit.trim_start_matches("deploy/")), "docs/DEPLOY.md shows {unit}");
    }

    // the rig's unit: not root either, hardened but for the devices it drives
    // (serial port, camera) and the real-time scheduling it may ask for
    let unit = "deploy/fingerlab-server.service";
    let text = read(unit);
    let keys: Vec<(&str, &str)> = text.lines().filter(|l| !l.starts_with('#')).filter_map(|l| l.split_once('=')).collect();
    let get = |k: &str| keys.iter().find(|(kk, _)| *kk == k).map(|(_, v)| *v);
    let all = |k: &str| keys.iter().filter(|(kk, _)| *kk == k).map(|(_, v)| *v).collect::<Vec<_>>();
    assert_eq!(get("ExecStart"), Some("/usr/local/bin/fingerlab-server --config /etc/fingerlab/rig.toml"), "{unit}");
    assert!(deploy_md.contains("/etc/fingerlab/rig.toml"), "docs/DEPLOY.md says where the rig's config goes");
    for (k, v) in [
        ("User", "fingerlab"),
        ("NoNewPrivileges", "yes"),
        ("ProtectSystem", "strict"),
        ("ProtectHome", "yes"),
        ("DevicePolicy", "closed"),
        ("CapabilityBoundingSet", ""),
        ("StateDirectory", "fingerlab"),
        ("WorkingDirectory", "/var/lib/fingerlab"),
        ("LimitRTPRIO", "99"),
        ("LimitMEMLOCK", "infinity"),
    ] {
        assert_eq!(get(k), Some(v), "{unit}: {k}={v}");
    }
    assert_eq!(all("DeviceAllow"), ["char-ttyACM rw", "char-ttyUSB rw", "char-video4linux rw"], "{unit}: the serial port and the camera only");
    // SCHED_FIFO with RLIMIT_RTPRIO: RestrictRealtime would forbid it
    assert_eq!(get("RestrictRealtime"), None, "{unit}: the loop may ask for SCHED_FIFO");
}

/// systemd's own reading of the units, where `systemd-analyze` is installed
/// (Debian's systemd, which the test command installs; a machine without it
/// fails the test unless `FINGERLAB_SKIP=systemd` asks for the skip): `verify` finds
/// nothing wrong but the binaries not being installed on this machine, and
/// `security --offline` rates each unit's exposure at most 4.0 of 10
/// ("OK"; an unhardened service is about 9.6, "UNSAFE").
#[test]
fn systemd_reads_the_units_and_rates_them_hardened() {
    let here = std::process::Command::new("systemd-analyze").arg("--version").output().map(drop).map_err(|e| format!("systemd-analyze: {e}"));
    if !fingerlab_tests::required("systemd", here) {
        return;
    }
    for unit in ["zenohd.service", "fingerlab-gateway.service", "fingerlab-server.service"] {
        let path = root().join("deploy").join(unit);
        let o = std::process::Command::new("systemd-analyze").args(["verify", "--man=no"]).arg(&path).output().expect("systemd-analyze verify");
        let complaints: Vec<String> = String::from_utf8_lossy(&o.stderr)
            .lines()
            .filter(|l| !l.contains("is not executable: No such file or directory"))
            .filter(|l| !l.trim().is_empty())
            .map(str::to_string)
            .collect();
        assert!(complaints.is_empty(), "systemd-analyze verify {unit}: {complaints:?}");
        let o = std::process::Command::new("systemd-analyze")
            .args(["security", "--offline=yes", "--no-pager"])
            .arg(&path)
            .output()
            .expect("systemd-analyze security");
        let out = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
        let level: f64 = out
            .lines()
            .find_map(|l| {
                l.split_once("Overall exposure level for ").and_then(|(_, r)| r.split_once(": ")).and_then(|(_, r)| r.split_whitespace().next()?.parse().ok())
            })
            .unwrap_or_else(|| panic!("systemd-analyze security {unit}: no exposure level in {out}"));
        eprintln!("deploy_files: systemd-analyze security {unit}: exposure {level}");
        assert!(level <= 4.0, "{unit}: exposure {level} of 10 (at most 4.0)");
    }
}

/// The Foxglove/Lichtblick layout plots only numeric fields the recorder
/// writes (their JSON Schemas, `fingerlab_proto::run_mcap`) and logs the
/// log stream, and its tree names only panels it configures.
#[test]
fn the_foxglove_layout_names_fields_the_recorder_writes() {
    use fingerlab_proto::run_mcap::Stream;
    let layout: serde_json::Value = serde_json::from_str(&read("deploy/foxglove/fingerlab-run.json")).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let mut plotted = BTreeSet::new();
    for (id, config) in panels {
        if id.starts_with("Plot!") {
            for path in config["paths"].as_array().unwrap() {
                let value = path["value"].as_str().unwrap();
                let (topic, field) = value.split_once('.').unwrap_or_else(|| panic!("{id}: '{value}' is not <topic>.<field>"));
                let stream = Stream::ALL.into_iter().find(|s| s.topic("twin") == topic).unwrap_or_else(|| panic!("{id}: no stream {topic}"));
                let schema: serde_json::Value = serde_json::from_str(stream.schema()).unwrap();
                assert_eq!(schema["properties"][field]["type"], "number", "{id}: {value} is not a number the recorder writes");
                plotted.insert(field.to_string());
            }
        } else if id.starts_with("Log!") {
            assert_eq!(config["topicToRender"], Stream::Log.topic("twin"), "{id}");
        } else {
            panic!("a panel this test does not know: {id}");
        }
    }
    // the paper's plots: reference and angle, command and pressure, error
    for field in ["reference_rad", "angle_rad", "command_kpa", "pressure_kpa", "error_rad"] {
        assert!(plotted.contains(field), "the layout does not plot {field}");
    }
    fn leaves(node: &serde_json::Value, out: &mut Vec<String>) {
        match node {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Object(o) => {
                for k in ["first", "second"] {
                    leaves(&o[k], out);
                }
            }
            other => panic!("not a layout node: {other}"),
        }
    }
    let mut shown = vec![];
    leaves(&layout["layout"], &mut shown);
    shown.sort();
    let mut configured: Vec<String> = panels.keys().cloned().collect();
    configured.sort();
    assert_eq!(shown, configured, "the layout shows exactly the panels it configures");
}
