//! `beholder keys`: the studio's CURVE keys in one directory: the
//! beholder's own pair (`beholder.key`, `beholder.key_secret`), a pair per
//! client and the allow list of clients with their roles (`clients.toml`).
//! The files are `mimikry_daemon::keys`'s.

use std::path::Path;

use anyhow::{Context, Result};
use clap::Subcommand;
use mimikry_daemon::keys::{self, AllowList, Role};

/// The allow list's file name in the keys directory.
pub(crate) const CLIENTS_FILE: &str = "clients.toml";
/// The beholder's own key pair's name in the keys directory.
pub(crate) const BEHOLDER_NAME: &str = "beholder";

/// A `beholder keys` command.
#[derive(Debug, Subcommand)]
pub(crate) enum KeysAction {
    /// Make the studio's keys: the beholder's key pair and an empty allow
    /// list in --dir (made with mode 700 if missing). Never overwrites.
    Init,
    /// Make a key pair for a client and admit it: NAME.key and
    /// NAME.key_secret in --dir (hand both to the client, the secret one
    /// over a trusted channel), NAME on the allow list with its role.
    Add {
        /// The client's name (`cam1`, `mimic-laptop`): letters, digits,
        /// `-` and `_`.
        name: String,
        /// spotter (pushes rays, receives its own commands), operator
        /// (commands, reads everything: the mimic, beholder send) or
        /// viewer (reads joints and status).
        #[arg(long, value_enum)]
        role: RoleArg,
    },
    /// Take a client off the allow list (its key files stay where they are).
    Remove {
        /// The client's name.
        name: String,
    },
    /// List the admitted clients: name, role, public key.
    List,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum RoleArg {
    Spotter,
    Operator,
    Viewer,
}

impl From<RoleArg> for Role {
    fn from(r: RoleArg) -> Role {
        match r {
            RoleArg::Spotter => Role::Spotter,
            RoleArg::Operator => Role::Operator,
            RoleArg::Viewer => Role::Viewer,
        }
    }
}

/// Carries out `action` on the keys directory `dir`; returns what to print.
pub(crate) fn run(action: &KeysAction, dir: &Path) -> Result<Vec<String>> {
    let clients_path = dir.join(CLIENTS_FILE);
    match action {
        KeysAction::Init => {
            make_private_dir(dir)?;
            let pair = keys::generate()?;
            let (public, _) = keys::write_pair(dir, BEHOLDER_NAME, &pair)?;
            if !clients_path.exists() {
                write_list(&clients_path, &AllowList::default())?;
            }
            Ok(vec![
                format!("beholder key pair written: {}", public.display()),
                format!(
                    "clients admitted: none yet (beholder keys add NAME --role ROLE; list: {})",
                    clients_path.display()
                ),
            ])
        }
        KeysAction::Add { name, role } => {
            check_name(name)?;
            keys::read_public(&keys::key_paths(dir, BEHOLDER_NAME).0)
                .context("no studio keys here: beholder keys init first")?;
            let mut list = AllowList::load(&clients_path)?;
            let pair = keys::generate()?;
            list.add(name, &pair.public, (*role).into())
                .map_err(|e| anyhow::anyhow!("{}: {e}", clients_path.display()))?;
            let (public, secret) = keys::write_pair(dir, name, &pair)?;
            write_list(&clients_path, &list)?;
            Ok(vec![
                format!("{name} admitted as {}", Role::from(*role)),
                format!(
                    "its keys: {} and {} (give it both, and the beholder's public {}.key)",
                    public.display(),
                    secret.display(),
                    BEHOLDER_NAME
                ),
            ])
        }
        KeysAction::Remove { name } => {
            let mut list = AllowList::load(&clients_path)?;
            if !list.remove(name) {
                anyhow::bail!("{}: no client named {name:?}", clients_path.display());
            }
            write_list(&clients_path, &list)?;
            Ok(vec![format!(
                "{name} removed from {}",
                clients_path.display()
            )])
        }
        KeysAction::List => {
            let list = AllowList::load(&clients_path)?;
            if list.clients.is_empty() {
                return Ok(vec![format!("no clients in {}", clients_path.display())]);
            }
            Ok(list
                .clients
                .iter()
                .map(|c| format!("{:<16} {:<9} {}", c.name, c.role, c.public_key))
                .collect())
        }
    }
}

fn check_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name != BEHOLDER_NAME
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    anyhow::ensure!(
        ok,
        "client name {name:?}: letters, digits, '-' and '_' only, and not {BEHOLDER_NAME:?}"
    );
    Ok(())
}

fn make_private_dir(dir: &Path) -> Result<()> {
    if dir.is_dir() {
        return Ok(());
    }
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        builder.mode(0o700);
    }
    builder
        .create(dir)
        .with_context(|| format!("keys directory {}", dir.display()))
}

/// Writes the allow list through a temporary file and a rename, so that a
/// beholder reading it meanwhile sees the old list or the new one.
fn write_list(path: &Path, list: &AllowList) -> Result<()> {
    let text = format!(
        "# The clients this studio's beholder admits (beholder keys add/remove).\n{}",
        list.to_toml()
            .with_context(|| format!("writing {}", path.display()))?
    );
    mimikry_daemon::write_replacing(path, &text)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_add_list_remove() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("keys");
        let said = run(&KeysAction::Init, &dir).unwrap();
        assert!(said[0].contains("beholder.key"), "{said:?}");
        // Twice: the pair is never overwritten.
        let e = run(&KeysAction::Init, &dir).unwrap_err().to_string();
        assert!(e.contains("beholder.key_secret"), "{e}");
        let add = |name: &str, role| {
            run(
                &KeysAction::Add {
                    name: name.into(),
                    role,
                },
                &dir,
            )
        };
        add("cam1", RoleArg::Spotter).unwrap();
        add("mimic", RoleArg::Operator).unwrap();
        assert!(add("cam1", RoleArg::Viewer).is_err());
        assert!(add("../x", RoleArg::Viewer).is_err());
        assert!(add("beholder", RoleArg::Viewer).is_err());
        let listed = run(&KeysAction::List, &dir).unwrap();
        assert_eq!(listed.len(), 2, "{listed:?}");
        assert!(listed[0].starts_with("cam1") && listed[0].contains("spotter"));
        // The client's pair is the one listed.
        let cam1 = keys::read_pair(&dir.join("cam1.key_secret")).unwrap();
        let list = AllowList::load(&dir.join(CLIENTS_FILE)).unwrap();
        assert_eq!(list.find(&cam1.public), Some(("cam1", Role::Spotter)));
        run(
            &KeysAction::Remove {
                name: "cam1".into(),
            },
            &dir,
        )
        .unwrap();
        let list = AllowList::load(&dir.join(CLIENTS_FILE)).unwrap();
        assert_eq!(list.find(&cam1.public), None);
        assert!(
            run(
                &KeysAction::Remove {
                    name: "cam1".into()
                },
                &dir
            )
            .is_err()
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o700);
        }
    }

    #[test]
    fn a_client_needs_the_studio_keys_first() {
        let dir = tempfile::tempdir().unwrap();
        let e = run(
            &KeysAction::Add {
                name: "cam1".into(),
                role: RoleArg::Spotter,
            },
            dir.path(),
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("beholder keys init"), "{e:#}");
    }
}
