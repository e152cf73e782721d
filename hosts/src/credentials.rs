//! Every host's own identity in a run: a name, a password, and (over TLS, the default) a
//! certificate of the run's own certificate authority with that name as its common name.
//!
//! The supervisor makes them at the start of a run into the run folder's `hosts/` (one file per
//! robot host, `hosts/<name>.json`, and its own `hosts/supervisor.json`, each mode 0600), or
//! takes a folder made ahead with `swarm credentials` for agents that listen and so start
//! before the run. A robot host is started with its own file (`swarm host --secret
//! hosts/<name>.json`) and with nothing that speaks for another host: what it may publish and
//! subscribe to follows from the name its certificate (or, over plain TCP, its password)
//! proves ([`crate::session`]'s access control).

use base64::Engine;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// The name the supervisor's session proves; no robot host may take it.
pub const SUPERVISOR: &str = "supervisor";

/// The format of a credentials file (its `swarm_credentials` field).
pub const FORMAT: u32 = 1;

/// What carries a host's bytes: the scenario's `[hosts] transport`.
pub use runtime::scenario::Transport as Link;

/// A certificate and its key, PEM.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tls {
    /// The run's certificate authority: the only issuer this session trusts.
    pub ca: String,
    /// This session's certificate (common name: its name), issued by `ca`.
    pub certificate: String,
    /// Its private key.
    pub key: String,
}

/// One session's identity in a run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Credentials {
    /// [`FORMAT`].
    pub swarm_credentials: u32,
    /// The run (or the set made ahead) they belong to.
    pub run: String,
    /// The name they prove: a robot host's `[[hosts.remote]] name`, or [`SUPERVISOR`].
    pub name: String,
    /// What carries the bytes.
    pub link: Link,
    /// The password of `name` (zenoh's user/password authentication).
    pub password: String,
    /// The certificate, over TLS.
    pub tls: Option<Tls>,
    /// The names and passwords this session lets in when another opens a link to it: every
    /// robot host for the supervisor, the supervisor for a robot host that listens, none for
    /// one that connects.
    pub accept: Vec<(String, String)>,
}

/// A host of the credentials to make: its name and whether it listens (the supervisor
/// connects to it, so it must let the supervisor in).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostSpec {
    /// Its name.
    pub name: String,
    /// It listens on an endpoint of its own.
    pub listens: bool,
}

fn random_hex(bytes: usize) -> Result<String, String> {
    use std::io::Read;
    let mut b = vec![0u8; bytes];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .map_err(|e| format!("cannot read /dev/urandom for the hosts' credentials: {e}"))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// A certificate of `name` signed by the authority `ca` (or the authority itself).
fn certificate(
    name: &str,
    ca: Option<&rcgen::Issuer<'_, rcgen::KeyPair>>,
) -> Result<(rcgen::CertificateParams, rcgen::KeyPair, String), String> {
    let fail = |e: rcgen::Error| format!("cannot make the certificate of {name}: {e}");
    let key = rcgen::KeyPair::generate().map_err(fail)?;
    // the name as the common name and as the one subject name: identity comes from the run's
    // authority and the name, not from an address (hosts are reached at whatever address)
    let mut params = rcgen::CertificateParams::new(vec![name.to_string()]).map_err(fail)?;
    params.distinguished_name = rcgen::DistinguishedName::new();
    params.distinguished_name.push(rcgen::DnType::CommonName, name);
    params.distinguished_name.push(rcgen::DnType::OrganizationName, "swarm");
    match ca {
        None => {
            params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Constrained(0));
            params.key_usages = vec![rcgen::KeyUsagePurpose::KeyCertSign, rcgen::KeyUsagePurpose::CrlSign];
            let cert = params.self_signed(&key).map_err(fail)?;
            let pem = cert.pem();
            Ok((params, key, pem))
        }
        Some(issuer) => {
            params.is_ca = rcgen::IsCa::ExplicitNoCa;
            params.key_usages = vec![rcgen::KeyUsagePurpose::DigitalSignature];
            params.extended_key_usages = vec![rcgen::ExtendedKeyUsagePurpose::ServerAuth, rcgen::ExtendedKeyUsagePurpose::ClientAuth];
            params.use_authority_key_identifier_extension = true;
            let cert = params.signed_by(&key, issuer).map_err(fail)?;
            let pem = cert.pem();
            Ok((params, key, pem))
        }
    }
}

/// Makes the credentials of a run: the supervisor's and one per host, over `link`. A new
/// authority each time; its key is not kept, so nobody can issue more.
pub fn make(run: &str, hosts: &[HostSpec], link: Link) -> Result<(Credentials, Vec<Credentials>), String> {
    if let Some(h) = hosts.iter().find(|h| h.name == SUPERVISOR) {
        return Err(format!("a robot host cannot be named {:?}: the supervisor is", h.name));
    }
    let ca = match link {
        Link::Quic | Link::Tls => {
            let (params, key, pem) = certificate(&format!("swarm run {run}"), None)?;
            Some((rcgen::Issuer::new(params, key), pem))
        }
        Link::Tcp => None,
    };
    let tls_of = |name: &str| -> Result<Option<Tls>, String> {
        match &ca {
            None => Ok(None),
            Some((issuer, ca_pem)) => {
                let (_, key, pem) = certificate(name, Some(issuer))?;
                Ok(Some(Tls { ca: ca_pem.clone(), certificate: pem, key: key.serialize_pem() }))
            }
        }
    };
    let sup_password = random_hex(32)?;
    let mut out = Vec::with_capacity(hosts.len());
    for h in hosts {
        out.push(Credentials {
            swarm_credentials: FORMAT,
            run: run.into(),
            name: h.name.clone(),
            link,
            password: random_hex(32)?,
            tls: tls_of(&h.name)?,
            accept: if h.listens { vec![(SUPERVISOR.into(), sup_password.clone())] } else { vec![] },
        });
    }
    let sup = Credentials {
        swarm_credentials: FORMAT,
        run: run.into(),
        name: SUPERVISOR.into(),
        link,
        password: sup_password,
        tls: tls_of(SUPERVISOR)?,
        accept: out.iter().map(|c| (c.name.clone(), c.password.clone())).collect(),
    };
    Ok((sup, out))
}

/// The file of `name`'s credentials in the folder `dir`.
pub fn file_of(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.json"))
}

/// Writes a private file (mode 0600), replacing what was there.
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    f.write_all(bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Writes the supervisor's and every host's credentials into `dir` (made, mode 0700).
pub fn write_all(dir: &Path, sup: &Credentials, hosts: &[Credentials]) -> Result<(), String> {
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| format!("cannot make the credentials' folder {}: {e}", dir.display()))?;
    // the supervisor's last: once it is there, every host's is
    for c in hosts.iter().chain(std::iter::once(sup)) {
        let text = serde_json::to_string_pretty(c).map_err(|e| format!("cannot write the credentials of {}: {e}", c.name))?;
        write_private(&file_of(dir, &c.name), format!("{text}\n").as_bytes())?;
    }
    Ok(())
}

/// Reads one credentials file, checked whole: its format, a name, a password, a certificate
/// and key over TLS.
pub fn read(path: &Path) -> Result<Credentials, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read the credentials {}: {e}", path.display()))?;
    let c: Credentials = serde_json::from_str(&text).map_err(|e| {
        format!(
            "the credentials {} are not a swarm credentials file ({e}); give the file the supervisor wrote for this host",
            path.display()
        )
    })?;
    let bad = |why: String| Err(format!("the credentials {}: {why}", path.display()));
    if c.swarm_credentials != FORMAT {
        return bad(format!("format {}, this swarm reads format {FORMAT}", c.swarm_credentials));
    }
    let plain = |s: &str| !s.is_empty() && s.len() <= 64 && s.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
    if !plain(&c.name) {
        return bad(format!("the name {:?} is not a host name", c.name));
    }
    let pw = |s: &str| s.len() >= 16 && s.chars().all(|ch| ch.is_ascii_alphanumeric());
    if !pw(&c.password) || c.accept.iter().any(|(u, p)| !plain(u) || !pw(p)) {
        return bad("a password is not of the form the supervisor writes".into());
    }
    match (&c.tls, c.link) {
        (None, Link::Quic | Link::Tls) => return bad(format!("{} without a certificate", c.link.scheme())),
        (Some(_), Link::Tcp) => return bad("a certificate for plain TCP".into()),
        (Some(t), Link::Quic | Link::Tls) => {
            for (what, pem, tag) in
                [("authority", &t.ca, "CERTIFICATE"), ("certificate", &t.certificate, "CERTIFICATE"), ("key", &t.key, "PRIVATE KEY")]
            {
                if !pem.contains(&format!("-----BEGIN {tag}-----")) {
                    return bad(format!("its {what} is not PEM"));
                }
            }
        }
        (None, Link::Tcp) => {}
    }
    Ok(c)
}

impl Credentials {
    /// The names and passwords this session lets in, as zenoh's dictionary file reads them.
    pub fn dictionary(&self) -> String {
        self.accept.iter().map(|(u, p)| format!("{u}:{p}\n")).collect()
    }

    /// Base64 of a PEM text, as zenoh's `*_base64` TLS settings take it.
    pub fn base64(pem: &str) -> String {
        base64::engine::general_purpose::STANDARD.encode(pem.as_bytes())
    }

    /// The names of the hosts the supervisor lets in.
    pub fn hosts(&self) -> Vec<&str> {
        self.accept.iter().map(|(u, _)| u.as_str()).collect()
    }
}

/// A private copy of a session's dictionary for zenoh to read at opening, removed when dropped.
pub struct DictionaryFile {
    path: PathBuf,
}

impl DictionaryFile {
    /// Writes `c`'s dictionary into a fresh private file of the temporary folder.
    pub fn new(c: &Credentials) -> Result<Self, String> {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("swarm-dictionary-{}-{k}-{}", std::process::id(), random_hex(8)?));
        // zenoh refuses an empty dictionary file as no dictionary: a name nobody has keeps it one
        let text = if c.accept.is_empty() { format!("nobody-{}:{}\n", random_hex(8)?, random_hex(32)?) } else { c.dictionary() };
        write_private(&path, text.as_bytes())?;
        Ok(Self { path })
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for DictionaryFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_gets_one_identity_per_host_and_the_files_read_back() {
        let hosts = [HostSpec { name: "b".into(), listens: false }, HostSpec { name: "c".into(), listens: true }];
        let (sup, hs) = make("run-1", &hosts, Link::Quic).unwrap();
        assert_eq!(sup.hosts(), vec!["b", "c"]);
        assert_ne!(hs[0].password, hs[1].password);
        assert_eq!(sup.accept[0], ("b".to_string(), hs[0].password.clone()));
        // only the host that listens lets the supervisor in
        assert!(hs[0].accept.is_empty());
        assert_eq!(hs[1].accept, vec![(SUPERVISOR.to_string(), sup.password.clone())]);
        let (t0, t1) = (hs[0].tls.as_ref().unwrap(), hs[1].tls.as_ref().unwrap());
        assert_eq!(t0.ca, t1.ca, "one authority per run");
        assert_ne!(t0.certificate, t1.certificate);
        let dir = std::env::temp_dir().join(format!("swarm-creds-{}", std::process::id()));
        write_all(&dir, &sup, &hs).unwrap();
        let mode =
            std::fs::metadata(file_of(&dir, "b")).map(|m| std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o777).unwrap();
        assert_eq!(mode, 0o600);
        assert_eq!(read(&file_of(&dir, "b")).unwrap(), hs[0]);
        assert_eq!(read(&file_of(&dir, SUPERVISOR)).unwrap(), sup);
        // another run's authority
        let (_, other) = make("run-2", &hosts, Link::Quic).unwrap();
        assert_ne!(other[0].tls.as_ref().unwrap().ca, t0.ca);
        // broken files say what is wrong
        std::fs::write(dir.join("x.json"), "swarm:abc\n").unwrap();
        assert!(
            read(&dir.join("x.json")).unwrap_err().contains("not a swarm credentials file"),
            "{}",
            read(&dir.join("x.json")).unwrap_err()
        );
        let mut bad = hs[0].clone();
        bad.tls = None;
        std::fs::write(dir.join("y.json"), serde_json::to_string(&bad).unwrap()).unwrap();
        assert!(read(&dir.join("y.json")).unwrap_err().contains("quic without a certificate"));
        assert!(make("r", &[HostSpec { name: SUPERVISOR.into(), listens: false }], Link::Tcp).is_err());
        let (_, tcp) = make("r", &hosts, Link::Tcp).unwrap();
        assert!(tcp[0].tls.is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
