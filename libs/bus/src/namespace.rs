//! Whose shared memory. iceoryx2 keeps its node and service state under one root folder
//! (/tmp/iceoryx2/) and its shared memory in /dev/shm under one prefix (`iox2_`), the same for
//! every user of the computer, and makes its files owner-only. So, left as it is, the first user's
//! 0750 root folder keeps every other user from creating a node at all, and a pipeline name one
//! user holds fails for the next. The bus gives each user a namespace of their own instead:
//! /tmp/iceoryx2-u<UID>/ and `iox2_u<UID>_`. An iceoryx2 config file that sets either (see
//! iceoryx2's config search: ./config/iceoryx2.toml, ~/.config/iceoryx2/, /etc/iceoryx2/) is
//! kept as it is.
//!
//! A domain splits one computer into several iceoryx2 instances, as if each were its own host: the
//! same pipeline name in two domains is two pipelines that cannot see each other (the link
//! between hosts joins them over the network). It is the `[supervisor] domain` of a pipeline file,
//! which the supervisor hands its services in [`DOMAIN_ENV`]; any tool run with that variable
//! set joins that domain. The domain is appended to the root folder and the prefix (whatever set
//! them): /tmp/iceoryx2-u<UID>-<domain>/ and `iox2_u<UID>_<domain>_`.

use std::os::unix::fs::MetadataExt;
use std::sync::OnceLock;

use iceoryx2::prelude::{Config, FileName, Path as IoxPath, SemanticString};

use crate::BusError;

/// The environment variable that names the process's domain (unset or empty: none).
pub const DOMAIN_ENV: &str = "PIXELNAV_DOMAIN";

static DOMAIN: OnceLock<Result<Option<String>, String>> = OnceLock::new();

/// Whether `name` can name a domain: 1 to 16 of A-Z a-z 0-9 - (it becomes part of file names;
/// no `_`, so that no domain's shared-memory prefix begins another's).
pub fn check_domain(name: &str) -> Result<(), String> {
    match pixelnav_types::topics::is_plain_name(name, 16) && !name.contains('_') {
        true => Ok(()),
        false => Err(format!(
            "domain {name:?} is invalid: use 1 to 16 characters of A-Z a-z 0-9 -"
        )),
    }
}

/// Joins `domain` for the rest of the process (the supervisor, before it opens its bus). Refused
/// once the bus has been opened in another domain, and for a name [`check_domain`] refuses.
pub fn set_domain(domain: Option<&str>) -> Result<(), BusError> {
    let want = domain.map(str::to_string);
    if let Some(d) = &want {
        check_domain(d).map_err(|e| BusError::new("domain", e))?;
    }
    let have = DOMAIN.get_or_init(|| Ok(want.clone()));
    match *have == Ok(want.clone()) {
        true => Ok(()),
        false => Err(BusError::new(
            "domain",
            format!("this process is in domain {have:?} already, cannot join {want:?}"),
        )),
    }
}

/// Refuses an invalid [`DOMAIN_ENV`] without settling the process's domain (a supervisor may still
/// join the one its pipeline file names).
pub fn check_domain_env() -> Result<(), BusError> {
    match std::env::var(DOMAIN_ENV) {
        Ok(d) if !d.is_empty() => check_domain(&d).map_err(|e| BusError::new(DOMAIN_ENV, e)),
        _ => Ok(()),
    }
}

/// The process's domain: the one set by [`set_domain`], else [`DOMAIN_ENV`]'s; an invalid
/// [`DOMAIN_ENV`] is an error (never silently the computer's one instance).
pub fn domain() -> Result<Option<&'static str>, BusError> {
    let d = DOMAIN.get_or_init(|| match std::env::var(DOMAIN_ENV) {
        Ok(d) if !d.is_empty() => check_domain(&d).map(|()| Some(d)),
        _ => Ok(None),
    });
    match d {
        Ok(d) => Ok(d.as_deref()),
        Err(e) => Err(BusError::new(DOMAIN_ENV, e.clone())),
    }
}

fn uid() -> u32 {
    // SAFETY: getuid has no failure mode.
    unsafe { libc::getuid() }
}

/// The iceoryx2 configuration every node, list and cleanup of the bus uses; an error when the
/// domain is invalid or cannot be put into iceoryx2's paths.
pub(crate) fn config() -> Result<&'static Config, BusError> {
    static CONFIG: OnceLock<Result<Config, BusError>> = OnceLock::new();
    CONFIG
        .get_or_init(build_config)
        .as_ref()
        .map_err(Clone::clone)
}

fn build_config() -> Result<Config, BusError> {
    let mut cfg = Config::global_config().clone();
    let defaults = Config::default();
    let uid = uid();
    if cfg.global.root_path() == defaults.global.root_path() {
        let root = cfg.global.root_path().to_string();
        let per_user = format!("{}-u{uid}/", root.trim_end_matches('/'));
        if let Ok(p) = IoxPath::new(per_user.as_bytes()) {
            cfg.global.set_root_path(&p);
        }
    }
    if cfg.global.prefix == defaults.global.prefix {
        let per_user = format!("{}u{uid}_", cfg.global.prefix);
        if let Ok(p) = FileName::new(per_user.as_bytes()) {
            cfg.global.prefix = p;
        }
    }
    if let Some(d) = domain()? {
        // Both or neither: a domain with its own folder but the shared prefix (or the other way
        // round) would not be a domain.
        let root = format!(
            "{}-{d}/",
            cfg.global.root_path().to_string().trim_end_matches('/')
        );
        let prefix = format!("{}{d}_", cfg.global.prefix);
        let too_long = |what: &str, e: &dyn std::fmt::Debug| {
            BusError::new(DOMAIN_ENV, format!("domain {d:?}: {what} invalid: {e:?}"))
        };
        let root = IoxPath::new(root.as_bytes()).map_err(|e| too_long(&root, &e))?;
        let prefix = FileName::new(prefix.as_bytes()).map_err(|e| too_long(&prefix, &e))?;
        cfg.global.set_root_path(&root);
        cfg.global.prefix = prefix;
    }
    Ok(cfg)
}

/// Why a node could not be created, as clearly as the files tell: the usual cause is a root
/// folder that another user owns.
pub(crate) fn node_error(node_name: &str, e: impl std::fmt::Debug) -> BusError {
    let cfg = match config() {
        Ok(cfg) => cfg,
        Err(e) => return e,
    };
    let root = cfg.global.root_path().to_string();
    let reason = match std::fs::metadata(&root) {
        Ok(m) if m.uid() != uid() => format!(
            "iceoryx2's folder {root} belongs to user {}, not to this user ({}): another user's \
             process holds this user's shared-memory namespace; remove the folder (and \
             /dev/shm/{}*) as that user, or as root",
            m.uid(),
            uid(),
            cfg.global.prefix
        ),
        _ => format!("cannot create iceoryx2 node under {root}: {e:?}"),
    };
    BusError::new(node_name, reason)
}
