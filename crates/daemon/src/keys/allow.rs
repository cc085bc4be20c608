//! The allow list: the clients the beholder admits, each by its public
//! key, with the role that says what it may do.

use std::fmt;
use std::path::Path;

use super::{Key, KeyError};

/// What a client may do, by its key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// A camera: pushes rays and frames, receives its own commands.
    Spotter,
    /// The mimic, `beholder send`: sends commands, reads everything.
    Operator,
    /// Reads joints and status only.
    Viewer,
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            Role::Spotter => "spotter",
            Role::Operator => "operator",
            Role::Viewer => "viewer",
        })
    }
}

/// One admitted client.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Client {
    /// Unique in the list: `cam1`, `mimic-laptop`.
    pub name: String,
    /// Z85, 40 characters.
    pub public_key: String,
    /// What it may do.
    pub role: Role,
}

/// The clients the beholder admits.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AllowList {
    /// In the file as `[[client]]` tables.
    #[serde(rename = "client", default)]
    pub clients: Vec<Client>,
}

impl AllowList {
    /// Parses and checks an allow list (`path` names it in the errors):
    /// every key valid Z85, no name and no key twice.
    pub fn parse(path: &Path, text: &str) -> Result<AllowList, KeyError> {
        let malformed = |reason: String| KeyError::Malformed {
            path: path.to_path_buf(),
            reason,
        };
        let list: AllowList = toml::from_str(text)
            .map_err(|e| malformed(e.to_string().trim_end().replace('\n', " ")))?;
        for (i, c) in list.clients.iter().enumerate() {
            let key = Key::from_z85(&c.public_key)
                .map_err(|e| malformed(format!("client {:?}: public_key: {e}", c.name)))?;
            if c.name.trim().is_empty() {
                return Err(malformed(format!("client {}: an empty name", i + 1)));
            }
            for earlier in &list.clients[..i] {
                if earlier.name == c.name {
                    return Err(malformed(format!("client {:?} is listed twice", c.name)));
                }
                if Key::from_z85(&earlier.public_key).ok() == Some(key) {
                    return Err(malformed(format!(
                        "clients {:?} and {:?} have the same key",
                        earlier.name, c.name
                    )));
                }
            }
        }
        Ok(list)
    }

    /// Reads the allow list at `path`; a missing file is an empty list.
    pub fn load(path: &Path) -> Result<AllowList, KeyError> {
        match std::fs::read_to_string(path) {
            Ok(text) => AllowList::parse(path, &text),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(AllowList::default()),
            Err(source) => Err(KeyError::Read {
                path: path.to_path_buf(),
                source,
            }),
        }
    }

    /// The name and role of the client with `key`, if it is admitted.
    pub fn find(&self, key: &Key) -> Option<(&str, Role)> {
        self.clients
            .iter()
            .find(|c| Key::from_z85(&c.public_key).ok().as_ref() == Some(key))
            .map(|c| (c.name.as_str(), c.role))
    }

    /// Adds a client; refuses a name or key already listed.
    pub fn add(&mut self, name: &str, key: &Key, role: Role) -> Result<(), String> {
        if let Some(c) = self.clients.iter().find(|c| c.name == name) {
            return Err(format!("a client named {:?} is listed already", c.name));
        }
        if let Some((other, _)) = self.find(key) {
            return Err(format!("client {other:?} has this key already"));
        }
        self.clients.push(Client {
            name: name.to_string(),
            public_key: key.z85(),
            role,
        });
        Ok(())
    }

    /// Removes the client `name`; false if it was not listed.
    pub fn remove(&mut self, name: &str) -> bool {
        let before = self.clients.len();
        self.clients.retain(|c| c.name != name);
        self.clients.len() != before
    }

    /// The list as the file holds it.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keys::generate;

    #[test]
    fn the_allow_list_says_who_a_key_is_and_refuses_repeats() {
        let (a, b) = (generate().unwrap().public, generate().unwrap().public);
        let mut list = AllowList::default();
        list.add("cam1", &a, Role::Spotter).unwrap();
        list.add("mimic", &b, Role::Operator).unwrap();
        assert!(list.add("cam1", &b, Role::Viewer).is_err());
        assert!(list.add("viewer", &a, Role::Viewer).is_err());
        let path = Path::new("clients.toml");
        let back = AllowList::parse(path, &list.to_toml().unwrap()).unwrap();
        assert_eq!(back, list);
        assert_eq!(back.find(&a), Some(("cam1", Role::Spotter)));
        assert_eq!(back.find(&generate().unwrap().public), None);
        assert!(list.remove("cam1"));
        assert_eq!(list.find(&a), None);
        // A file with the same key twice, a bad key, an unknown role or key.
        let twice = format!(
            "[[client]]\nname = \"x\"\npublic_key = \"{a}\"\nrole = \"viewer\"\n\
             [[client]]\nname = \"y\"\npublic_key = \"{a}\"\nrole = \"viewer\"\n"
        );
        let e = AllowList::parse(path, &twice).unwrap_err().to_string();
        assert!(e.contains("same key"), "{e}");
        for bad in [
            "[[client]]\nname = \"x\"\npublic_key = \"abc\"\nrole = \"viewer\"\n".to_string(),
            format!("[[client]]\nname = \"x\"\npublic_key = \"{a}\"\nrole = \"admin\"\n"),
            format!("[[client]]\nname = \"x\"\npublic_key = \"{a}\"\nrole = \"viewer\"\nx = 1\n"),
        ] {
            let e = AllowList::parse(path, &bad).unwrap_err().to_string();
            assert!(e.starts_with("key file clients.toml:"), "{e}");
        }
        // No file yet: nobody is admitted.
        assert_eq!(
            AllowList::load(Path::new("/nonexistent/clients.toml")).unwrap(),
            AllowList::default()
        );
    }
}
