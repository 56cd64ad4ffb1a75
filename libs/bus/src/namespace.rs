//! Whose shared memory. iceoryx2 keeps its node and service state under one root folder
//! (/tmp/iceoryx2/) and its shared memory in /dev/shm under one prefix (`iox2_`), the same for
//! every user of the computer, and makes its files owner-only. So, left as it is, the first user's
//! 0750 root folder keeps every other user from creating a node at all, and a pipeline name one
//! user holds fails for the next. The bus gives each user a namespace of their own instead:
//! /tmp/iceoryx2-u<UID>/ and `iox2_u<UID>_`. An iceoryx2 config file that sets either (see
//! iceoryx2's config search: ./config/iceoryx2.toml, ~/.config/iceoryx2/, /etc/iceoryx2/) is
//! kept as it is.

use std::os::unix::fs::MetadataExt;
use std::sync::OnceLock;

use iceoryx2::prelude::{Config, FileName, Path as IoxPath, SemanticString};

use crate::BusError;

fn uid() -> u32 {
    // SAFETY: getuid has no failure mode.
    unsafe { libc::getuid() }
}

/// The iceoryx2 configuration every node, list and cleanup of the bus uses.
pub(crate) fn config() -> &'static Config {
    static CONFIG: OnceLock<Config> = OnceLock::new();
    CONFIG.get_or_init(|| {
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
        cfg
    })
}

/// Why a node could not be created, as clearly as the files tell: the usual cause is a root
/// folder that another user owns.
pub(crate) fn node_error(node_name: &str, e: impl std::fmt::Debug) -> BusError {
    let root = config().global.root_path().to_string();
    let reason = match std::fs::metadata(&root) {
        Ok(m) if m.uid() != uid() => format!(
            "iceoryx2's folder {root} belongs to user {}, not to this user ({}): another user's \
             process holds this user's shared-memory namespace; remove the folder (and \
             /dev/shm/{}*) as that user, or as root",
            m.uid(),
            uid(),
            config().global.prefix
        ),
        _ => format!("cannot create iceoryx2 node under {root}: {e:?}"),
    };
    BusError::new(node_name, reason)
}
