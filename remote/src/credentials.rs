//! A run's credentials (`unload certs`): a CA of its own, the head's certificate
//! (for the names remote roles reach it by) and one client certificate per remote
//! role, whose common name says what the role is (`actor-N`, `learner`). Keys are
//! written 0600 and never overwritten; the CA's key (`ca.key`) signs more roles later
//! and stays with the operator.

use std::io::Write;
use std::ops::Range;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose, SanType,
};
use unload_launcher::zenoh_link::{CertRole, Credentials};

/// What to make.
#[derive(Clone, Debug)]
pub struct CertPlan {
    /// The remote actor ids to make certificates for.
    pub actors: Range<u32>,
    /// Whether to make the remote learner's certificate.
    pub learner: bool,
    /// The names and addresses remote roles reach the head by (its certificate's
    /// subject alternative names).
    pub head_names: Vec<String>,
    /// When the certificates are valid.
    pub valid: Range<SystemTime>,
}

/// Makes the certificates of `plan` in `out` (created 0700), with a new CA when `out`
/// holds none, else with its CA (to add roles to a live run), and the head's when it
/// has none; a role that has a certificate already is an error. Returns the files
/// written.
pub fn make_credentials(out: &Path, plan: &CertPlan) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(
        plan.valid.start < plan.valid.end,
        "the certificates' validity ends before it starts"
    );
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", out.display()))?;
    let credentials = Credentials {
        dir: std::path::absolute(out)?,
    };
    let roles: Vec<CertRole> = (!credentials.cert(CertRole::Head).exists())
        .then_some(CertRole::Head)
        .into_iter()
        .chain(plan.actors.clone().map(CertRole::Actor))
        .chain(plan.learner.then_some(CertRole::Learner))
        .collect();
    if let Some(role) = roles.iter().find(|r| credentials.cert(**r).exists()) {
        anyhow::bail!(
            "{} exists; remove it (and its key) to make it again",
            credentials.cert(*role).display()
        );
    }
    anyhow::ensure!(
        !(roles.contains(&CertRole::Head) && plan.head_names.is_empty()),
        "the head's certificate needs at least one name remote roles reach it by (--head-name)"
    );
    let mut written = Vec::new();
    let issuer = ca_issuer(&credentials, &plan.valid, &mut written)?;
    for role in roles {
        let name = role.common_name();
        let mut leaf = params(&name, &plan.valid);
        leaf.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        (leaf.subject_alt_names, leaf.extended_key_usages) = match role {
            CertRole::Head => (
                plan.head_names
                    .iter()
                    .map(|n| san(n))
                    .collect::<anyhow::Result<_>>()?,
                vec![ExtendedKeyUsagePurpose::ServerAuth],
            ),
            _ => (vec![san(&name)?], vec![ExtendedKeyUsagePurpose::ClientAuth]),
        };
        let key = KeyPair::generate()?;
        let cert = leaf.signed_by(&key, &issuer)?;
        let (cert_path, key_path) = (credentials.cert(role), credentials.key(role));
        write_pair((&cert_path, &cert.pem()), (&key_path, &key), &mut written)?;
    }
    Ok(written)
}

/// The run's CA: the one in `credentials`, or a new one written there.
fn ca_issuer(
    credentials: &Credentials,
    valid: &Range<SystemTime>,
    written: &mut Vec<PathBuf>,
) -> anyhow::Result<Issuer<'static, KeyPair>> {
    let (cert, key) = (credentials.ca(), credentials.ca_key());
    if key.exists() {
        let read = |path: &Path| {
            std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))
        };
        let signing_key = KeyPair::from_pem(&read(&key)?)
            .map_err(|e| anyhow::anyhow!("{} is not a PEM private key: {e}", key.display()))?;
        return Issuer::from_ca_cert_pem(&read(&cert)?, signing_key)
            .map_err(|e| anyhow::anyhow!("{} is not a PEM CA certificate: {e}", cert.display()));
    }
    let signing_key = KeyPair::generate()?;
    let mut ca = params("unload run CA", valid);
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_cert = ca.self_signed(&signing_key)?;
    write_pair((&cert, &ca_cert.pem()), (&key, &signing_key), written)?;
    Ok(Issuer::new(ca, signing_key))
}

fn params(common_name: &str, valid: &Range<SystemTime>) -> CertificateParams {
    let mut params = CertificateParams::default();
    params
        .distinguished_name
        .push(DnType::CommonName, common_name);
    params.not_before = valid.start.into();
    params.not_after = valid.end.into();
    params
}

fn san(name: &str) -> anyhow::Result<SanType> {
    Ok(match name.parse() {
        Ok(ip) => SanType::IpAddress(ip),
        Err(_) => SanType::DnsName(
            name.to_string()
                .try_into()
                .map_err(|e| anyhow::anyhow!("head name {name:?} is not a DNS name: {e}"))?,
        ),
    })
}

/// Writes a certificate (0644) and its private key (0600) as new files.
fn write_pair(
    (cert_path, cert_pem): (&Path, &str),
    (key_path, key): (&Path, &KeyPair),
    written: &mut Vec<PathBuf>,
) -> anyhow::Result<()> {
    write_new(cert_path, cert_pem.as_bytes(), 0o644, written)?;
    write_new(key_path, key.serialize_pem().as_bytes(), 0o600, written)
}

/// Writes a new file with `mode` (never one that exists).
fn write_new(
    path: &Path,
    bytes: &[u8],
    mode: u32,
    written: &mut Vec<PathBuf>,
) -> anyhow::Result<()> {
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    file.write_all(bytes)?;
    file.sync_all()?;
    written.push(path.to_path_buf());
    Ok(())
}
