//! `fingerlab-server lab-certs`: a test lab's certificate authority, one
//! certificate and key per identity (routers, rig servers, clients, viewers),
//! and the router configuration whose access control names those identities
//! (docs/DEPLOY.md, Certificates).
//!
//! The identity a zenoh router sees is the certificate's common name: the
//! rig's name for a rig server, the person's or tool's name for a client. So
//! every name must be unique across roles, and a rig's name is its rig id.
//! What this does not do: revoke, renew, or keep the CA key anywhere safer
//! than the output folder. A lab with its own PKI uses that instead and only
//! takes [`router_config`]'s shape.

use std::path::{Path, PathBuf};

use clap::Args;
use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair, KeyUsagePurpose};
use serde_json::{Value, json};

/// `fingerlab-server lab-certs`.
#[derive(Debug, Clone, Args)]
pub struct LabCertsArgs {
    /// Folder to write into (created; existing files of the same names are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// A rig server identity (the rig id; repeat for more).
    #[arg(long = "rig", value_name = "NAME")]
    pub rigs: Vec<String>,
    /// A client identity: may read everything and send commands (repeat for more).
    #[arg(long = "client", value_name = "NAME")]
    pub clients: Vec<String>,
    /// A viewer identity: may read, may not query `cmd/**` (repeat for more).
    #[arg(long = "viewer", value_name = "NAME")]
    pub viewers: Vec<String>,
    /// A router identity (repeat for a second site's router).
    #[arg(long = "router", value_name = "NAME", default_value = "router")]
    pub routers: Vec<String>,
    /// An address or host name others reach a listener at: `ADDR` for every
    /// router and rig certificate, `NAME=ADDR` for one identity (repeat).
    #[arg(long = "san", value_name = "[NAME=]ADDR")]
    pub sans: Vec<String>,
    /// The endpoint the router's configuration listens on.
    #[arg(long, value_name = "ENDPOINT", default_value = "tls/0.0.0.0:7447")]
    pub router_listen: String,
    /// Where every further router (a second site's) connects to the first:
    /// an address in the first router's certificate (`--san <first>=ADDR`).
    /// Default `tls/<first router's name>:<the listen port>`.
    #[arg(long, value_name = "ENDPOINT")]
    pub router_connect: Option<String>,
    /// Days the certificates are valid.
    #[arg(long, value_name = "DAYS", default_value_t = 365)]
    pub days: u32,
}

/// Who an identity is, as the router's access control sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A zenoh router of the lab.
    Router,
    /// A rig's server: the only one that may answer and publish under `fingerlab/<rig>/**`.
    Rig,
    /// A client: reads everything, sends commands.
    Client,
    /// A viewer: reads everything, sends no commands.
    Viewer,
}

/// The identities of one lab.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Lab {
    /// Router names.
    pub routers: Vec<String>,
    /// Rig ids.
    pub rigs: Vec<String>,
    /// Client names.
    pub clients: Vec<String>,
    /// Viewer names.
    pub viewers: Vec<String>,
}

impl Lab {
    fn identities(&self) -> impl Iterator<Item = (Role, &String)> {
        self.routers
            .iter()
            .map(|n| (Role::Router, n))
            .chain(self.rigs.iter().map(|n| (Role::Rig, n)))
            .chain(self.clients.iter().map(|n| (Role::Client, n)))
            .chain(self.viewers.iter().map(|n| (Role::Viewer, n)))
    }

    /// Checks the names: rig ids as the protocol spells them, the others as
    /// client names, every name once across all roles (the router tells
    /// identities apart by common name only).
    pub fn check(&self) -> Result<(), String> {
        if self.routers.is_empty() {
            return Err("a lab needs at least one --router".into());
        }
        let mut seen = std::collections::BTreeSet::new();
        for (role, name) in self.identities() {
            match role {
                Role::Rig => fingerlab_proto::RigId::new(name).map(|_| ()).map_err(|e| e.message)?,
                _ => fingerlab_proto::validate::client_name(name).map(|_| ()).map_err(|e| e.message)?,
            }
            if !seen.insert(name.as_str()) {
                return Err(format!("'{name}' is named twice: every identity needs its own name (the router tells them apart by it)"));
            }
        }
        Ok(())
    }
}

/// The file names of an identity's certificate and key in the output folder.
pub fn cert_files(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (dir.join(format!("{name}.pem")), dir.join(format!("{name}.key")))
}

/// Makes the CA, every identity's certificate and key, and `router.json5`
/// (one per router when there are several: `<router>.json5`). Returns the
/// files written.
pub fn run(args: &LabCertsArgs) -> anyhow::Result<Vec<PathBuf>> {
    let lab = Lab { routers: args.routers.clone(), rigs: args.rigs.clone(), clients: args.clients.clone(), viewers: args.viewers.clone() };
    lab.check().map_err(|e| anyhow::anyhow!(e))?;
    if !(1..=3650).contains(&args.days) {
        anyhow::bail!("--days must be in [1, 3650]");
    }
    std::fs::create_dir_all(&args.out).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", args.out.display()))?;
    let out = args.out.canonicalize()?;
    let mut written = Vec::new();

    let ca_key = KeyPair::generate()?;
    let mut ca_params = params("fingerlab lab CA", args.days)?;
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca = CertifiedIssuer::self_signed(ca_params, ca_key)?;
    written.push(write(&out.join("ca.pem"), &ca.pem(), false)?);
    written.push(write(&out.join("ca.key"), &ca.key().serialize_pem(), true)?);

    for (role, name) in lab.identities() {
        let mut p = params(name, args.days)?;
        let mut sans = vec![name.clone()];
        for s in &args.sans {
            match s.split_once('=') {
                // one identity's own address: any role (a gateway's HTTPS name too)
                Some((who, addr)) if who == name => sans.push(addr.into()),
                Some(_) => {}
                None if matches!(role, Role::Router | Role::Rig) => sans.push(s.clone()),
                None => {}
            }
        }
        p.subject_alt_names = CertificateParams::new(sans)?.subject_alt_names;
        p.is_ca = IsCa::ExplicitNoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        // every identity both listens (routers, peers) and connects
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &ca)?;
        let (cert_path, key_path) = cert_files(&out, name);
        written.push(write(&cert_path, &cert.pem(), false)?);
        written.push(write(&key_path, &key.serialize_pem(), true)?);
    }

    let dir = out.display().to_string();
    let first = match &args.router_connect {
        Some(ep) if !ep.starts_with("tls/") => anyhow::bail!("--router-connect '{ep}' must be a tls/ endpoint (routers link over mutual TLS)"),
        Some(ep) => ep.clone(),
        None => {
            let port = args.router_listen.rsplit_once(':').map_or("7447", |(_, p)| p);
            format!("tls/{}:{port}", lab.routers[0])
        }
    };
    for (i, router) in lab.routers.iter().enumerate() {
        // a second site's router connects to the first
        let peers: Vec<String> = if i == 0 { vec![] } else { vec![first.clone()] };
        let text = serde_json::to_string_pretty(&router_config(&lab, router, &dir, &args.router_listen, &peers))?;
        let file = if lab.routers.len() == 1 { "router.json5".to_string() } else { format!("{router}.json5") };
        written.push(write(&out.join(file), &format!("{text}\n"), false)?);
    }
    Ok(written)
}

fn params(common_name: &str, days: u32) -> anyhow::Result<CertificateParams> {
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, common_name);
    dn.push(DnType::OrganizationName, "fingerlab lab");
    p.distinguished_name = dn;
    let now = std::time::SystemTime::now();
    // an hour back, so a host whose clock is a little behind accepts it at once
    p.not_before = (now - std::time::Duration::from_secs(3600)).into();
    p.not_after = (now + std::time::Duration::from_secs(u64::from(days) * 86_400)).into();
    Ok(p)
}

fn write(path: &Path, text: &str, secret: bool) -> anyhow::Result<PathBuf> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    let mode = if secret { 0o600 } else { 0o644 };
    let mut f =
        std::fs::OpenOptions::new().write(true).create_new(true).mode(mode).open(path).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    f.write_all(text.as_bytes())?;
    Ok(path.to_path_buf())
}

/// What each role may do, as zenoh `access_control` rules, and the router's
/// TLS: the configuration of router `router` for `lab`, certificates in `dir`
/// (deploy/zenoh/router.json5 is this for the lab of its comments).
///
/// Flows are the router's: `ingress` is what a participant sends the router,
/// `egress` what the router forwards to it. A participant gets nothing the
/// router may not forward to it, so a client needs egress `put`, `reply` and
/// `liveliness_token` as well as its ingress subscriptions and queries.
pub fn router_config(lab: &Lab, router: &str, dir: &str, listen: &str, connect: &[String]) -> Value {
    let (cert, key) = (format!("{dir}/{router}.pem"), format!("{dir}/{router}.key"));
    let read_in = json!(["declare_subscriber", "liveliness_query", "declare_liveliness_subscriber"]);
    let delivered = json!(["put", "delete", "reply", "liveliness_token"]);
    let mut rules = vec![
        json!({ "id": "read", "flows": ["ingress"], "permission": "allow", "messages": read_in, "key_exprs": ["fingerlab/**"] }),
        json!({ "id": "delivered", "flows": ["egress"], "permission": "allow", "messages": delivered, "key_exprs": ["fingerlab/**"] }),
        json!({ "id": "command", "flows": ["ingress"], "permission": "allow", "messages": ["query"], "key_exprs": ["fingerlab/**"] }),
        json!({ "id": "look", "flows": ["ingress"], "permission": "allow", "messages": ["query"],
                "key_exprs": ["fingerlab/*/status", "fingerlab/*/runs", "fingerlab/*/runs/**"] }),
        // a rig learns who listens (so that it publishes) and gets queries for its own keys only
        json!({ "id": "rig-listeners", "flows": ["egress"], "permission": "allow",
                "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"], "key_exprs": ["fingerlab/**"] }),
        json!({ "id": "routers", "flows": ["ingress", "egress"], "permission": "allow",
                "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                             "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
                "key_exprs": ["fingerlab/**"] }),
    ];
    let mut subjects = vec![];
    let mut policies = vec![];
    let group = |id: &str, names: &[String]| json!({ "id": id, "cert_common_names": names });
    if !lab.routers.is_empty() {
        subjects.push(group("routers", &lab.routers));
        policies.push(json!({ "rules": ["routers"], "subjects": ["routers"] }));
    }
    if !lab.clients.is_empty() {
        subjects.push(group("clients", &lab.clients));
        policies.push(json!({ "rules": ["read", "delivered", "command"], "subjects": ["clients"] }));
    }
    if !lab.viewers.is_empty() {
        subjects.push(group("viewers", &lab.viewers));
        policies.push(json!({ "rules": ["read", "delivered", "look"], "subjects": ["viewers"] }));
    }
    for rig in &lab.rigs {
        let own = format!("fingerlab/{rig}/**");
        rules.push(json!({ "id": format!("rig-{rig}"), "flows": ["ingress"], "permission": "allow",
                           "messages": ["put", "delete", "declare_queryable", "reply", "liveliness_token"], "key_exprs": [own] }));
        rules.push(json!({ "id": format!("rig-{rig}-queries"), "flows": ["egress"], "permission": "allow",
                           "messages": ["query"], "key_exprs": [own] }));
        subjects.push(json!({ "id": format!("rig-{rig}"), "cert_common_names": [rig] }));
        policies.push(json!({ "rules": [format!("rig-{rig}"), format!("rig-{rig}-queries"), "rig-listeners"], "subjects": [format!("rig-{rig}")] }));
    }
    json!({
        "mode": "router",
        "listen": { "endpoints": [listen] },
        "connect": { "endpoints": connect },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": { "link": { "tls": {
            "root_ca_certificate": format!("{dir}/ca.pem"),
            "listen_certificate": cert,
            "listen_private_key": key,
            "connect_certificate": cert,
            "connect_private_key": key,
            "enable_mtls": true,
            "verify_name_on_connect": true,
        } } },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustls_pki_types::{CertificateDer, UnixTime, pem::PemObject};

    fn args(dir: &Path) -> LabCertsArgs {
        LabCertsArgs {
            out: dir.into(),
            rigs: vec!["finger1".into(), "finger2".into()],
            clients: vec!["ada".into()],
            viewers: vec!["guest".into()],
            routers: vec!["router".into()],
            sans: vec!["localhost".into(), "finger1=10.0.0.2".into()],
            router_listen: "tls/0.0.0.0:7447".into(),
            router_connect: None,
            days: 30,
        }
    }

    fn der(path: &Path) -> CertificateDer<'static> {
        CertificateDer::from_pem_file(path).unwrap()
    }

    #[test]
    fn every_certificate_chains_to_the_lab_ca_and_names_its_identity() {
        let dir = tempfile::tempdir().unwrap();
        run(&args(dir.path())).unwrap();
        let ca = der(&dir.path().join("ca.pem"));
        let anchor = webpki::anchor_from_trusted_cert(&ca).unwrap();
        let now = UnixTime::now();
        for (name, server_name) in [("router", Some("localhost")), ("finger1", Some("10.0.0.2")), ("finger2", Some("finger2")), ("ada", None), ("guest", None)]
        {
            let cert = der(&dir.path().join(format!("{name}.pem")));
            let ee = webpki::EndEntityCert::try_from(&cert).unwrap();
            let algs = webpki::ALL_VERIFICATION_ALGS;
            ee.verify_for_usage(algs, std::slice::from_ref(&anchor), &[], now, webpki::KeyUsage::client_auth(), None, None)
                .unwrap_or_else(|e| panic!("{name} as a client: {e}"));
            ee.verify_for_usage(algs, std::slice::from_ref(&anchor), &[], now, webpki::KeyUsage::server_auth(), None, None)
                .unwrap_or_else(|e| panic!("{name} as a server: {e}"));
            if let Some(sn) = server_name {
                let sn = rustls_pki_types::ServerName::try_from(sn).unwrap();
                ee.verify_is_valid_for_subject_name(&sn).unwrap_or_else(|e| panic!("{name} for {sn:?}: {e}"));
            }
            // the common name is what the router's access control reads
            let (_, x) = x509_parser::parse_x509_certificate(&cert).unwrap();
            assert_eq!(x.subject().iter_common_name().next().unwrap().as_str().unwrap(), name);
            let key = std::fs::read_to_string(dir.path().join(format!("{name}.key"))).unwrap();
            assert!(key.contains("PRIVATE KEY"));
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(dir.path().join(format!("{name}.key"))).unwrap().permissions().mode() & 0o777, 0o600);
        }
        // finger2 was not given 10.0.0.2
        let ee_der = der(&dir.path().join("finger2.pem"));
        let ee = webpki::EndEntityCert::try_from(&ee_der).unwrap();
        assert!(ee.verify_is_valid_for_subject_name(&rustls_pki_types::ServerName::try_from("10.0.0.2").unwrap()).is_err());
        // a certificate of another CA does not chain
        let other = tempfile::tempdir().unwrap();
        run(&args(other.path())).unwrap();
        let foreign = der(&other.path().join("ada.pem"));
        let ee = webpki::EndEntityCert::try_from(&foreign).unwrap();
        assert!(ee.verify_for_usage(webpki::ALL_VERIFICATION_ALGS, &[anchor], &[], now, webpki::KeyUsage::client_auth(), None, None).is_err());
    }

    #[test]
    fn the_router_config_it_writes_is_one_zenoh_reads() {
        let dir = tempfile::tempdir().unwrap();
        run(&args(dir.path())).unwrap();
        let text = std::fs::read_to_string(dir.path().join("router.json5")).unwrap();
        zenoh::Config::from_json5(&text).unwrap();
    }

    /// The lab of the committed examples (deploy/zenoh/router.json5 and
    /// site2.json5, deploy/compose.yaml, docs/DEPLOY.md's walk-through).
    fn example_lab() -> Lab {
        Lab {
            routers: vec!["router".into(), "site2".into()],
            rigs: vec!["finger1".into(), "finger2".into(), "finger3".into()],
            clients: vec!["ada".into(), "gateway".into()],
            viewers: vec!["guest".into()],
        }
    }

    fn committed(file: &str) -> Value {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh").join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        zenoh::Config::from_json5(&text).unwrap();
        json5::from_str(&text).unwrap()
    }

    #[test]
    fn the_committed_example_is_what_lab_certs_writes_for_its_lab() {
        let made = router_config(&example_lab(), "router", "/etc/fingerlab/certs", "tls/0.0.0.0:7447", &[]);
        assert_eq!(committed("router.json5"), made, "deploy/zenoh/router.json5 drifted from lab_certs::router_config");
    }

    #[test]
    fn the_committed_second_site_is_what_lab_certs_writes_for_its_lab() {
        let made = router_config(&example_lab(), "site2", "/etc/fingerlab/certs", "tls/0.0.0.0:7447", &["tls/10.0.0.1:7447".into()]);
        assert_eq!(committed("site2.json5"), made, "deploy/zenoh/site2.json5 drifted from lab_certs::router_config");
    }

    #[test]
    fn a_second_router_connects_to_the_first_and_trusts_it() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = args(dir.path());
        a.routers = vec!["site1".into(), "site2".into()];
        a.sans = vec!["site1=10.0.0.1".into(), "site2=10.1.0.1".into(), "ada=lab.example.org".into()];
        run(&a).unwrap();
        assert!(!dir.path().join("router.json5").exists(), "two routers: one file each, by name");
        let read = |f: &str| -> Value { json5::from_str(&std::fs::read_to_string(dir.path().join(f)).unwrap()).unwrap() };
        let (one, two) = (read("site1.json5"), read("site2.json5"));
        assert_eq!(one["connect"]["endpoints"], json!([]));
        assert_eq!(two["connect"]["endpoints"], json!(["tls/site1:7447"]), "by default the first router's name and the listen port");
        for cfg in [&one, &two] {
            let subjects = cfg["access_control"]["subjects"].as_array().unwrap();
            let routers = subjects.iter().find(|s| s["id"] == "routers").unwrap();
            assert_eq!(routers["cert_common_names"], json!(["site1", "site2"]));
        }
        assert!(two["transport"]["link"]["tls"]["connect_certificate"].as_str().unwrap().ends_with("/site2.pem"));
        // NAME=ADDR names any identity; a bare ADDR only routers and rigs
        let ada = der(&dir.path().join("ada.pem"));
        let ee = webpki::EndEntityCert::try_from(&ada).unwrap();
        ee.verify_is_valid_for_subject_name(&rustls_pki_types::ServerName::try_from("lab.example.org").unwrap()).unwrap();
        let site1 = der(&dir.path().join("site1.pem"));
        let ee = webpki::EndEntityCert::try_from(&site1).unwrap();
        ee.verify_is_valid_for_subject_name(&rustls_pki_types::ServerName::try_from("10.0.0.1").unwrap()).unwrap();
        assert!(ee.verify_is_valid_for_subject_name(&rustls_pki_types::ServerName::try_from("10.1.0.1").unwrap()).is_err());

        a.router_connect = Some("tls/10.0.0.1:7447".into());
        a.router_listen = "tls/0.0.0.0:7450".into();
        run(&a).unwrap();
        assert_eq!(read("site2.json5")["connect"]["endpoints"], json!(["tls/10.0.0.1:7447"]));
        assert_eq!(read("site2.json5")["listen"]["endpoints"], json!(["tls/0.0.0.0:7450"]));
        a.router_connect = None;
        run(&a).unwrap();
        assert_eq!(read("site2.json5")["connect"]["endpoints"], json!(["tls/site1:7450"]));
        a.router_connect = Some("tcp/10.0.0.1:7447".into());
        assert!(run(&a).unwrap_err().to_string().contains("tls/"));
    }

    #[test]
    fn the_client_example_is_one_zenoh_reads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh/client.json5");
        zenoh::Config::from_json5(&std::fs::read_to_string(path).unwrap()).unwrap();
    }

    #[test]
    fn names_are_checked() {
        let mut lab = Lab { routers: vec!["router".into()], rigs: vec!["finger1".into()], clients: vec!["finger1".into()], viewers: vec![] };
        assert!(lab.check().unwrap_err().contains("twice"));
        lab.clients = vec!["a b".into()];
        assert!(lab.check().is_err());
        lab.clients = vec!["ada".into()];
        lab.check().unwrap();
    }
}
