//! The operators' file: one user a line, `NAME ROLE HASH`, with salted PBKDF2-HMAC-SHA256
//! password hashes (`pbkdf2-sha256$ITERATIONS$SALT_HEX$HASH_HEX`), `#` comments. No password is
//! ever stored in plain text; the file must not be readable or writable by others (the gateway
//! refuses to start otherwise). `lathe-avc gateway-user add NAME` writes entries.

use crate::GatewayError;
use std::path::Path;

/// PBKDF2 iterations of new hashes (OWASP's 2023 figure for PBKDF2-HMAC-SHA256).
pub const PBKDF2_ITERATIONS: u32 = 600_000;
const SALT_BYTES: usize = 16;
const HASH_BYTES: usize = 32;
const SCHEME: &str = "pbkdf2-sha256";

/// What a user may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Reads only (as anonymous, but authenticated).
    Viewer,
    /// Reads and calls the methods (ResetFault, RequestStop).
    Operator,
}

impl Role {
    /// Parses `operator` or `viewer`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "operator" => Some(Self::Operator),
            "viewer" => Some(Self::Viewer),
            _ => None,
        }
    }

    /// The file's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Operator => "operator",
            Self::Viewer => "viewer",
        }
    }
}

/// One user of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct User {
    /// Login name.
    pub name: String,
    /// Role.
    pub role: Role,
    /// The password hash, `pbkdf2-sha256$ITERATIONS$SALT_HEX$HASH_HEX`.
    pub hash: String,
}

fn derive(password: &str, salt: &[u8], iterations: u32) -> [u8; HASH_BYTES] {
    let mut out = [0u8; HASH_BYTES];
    pbkdf2::pbkdf2_hmac::<sha2::Sha256>(password.as_bytes(), salt, iterations, &mut out);
    out
}

/// A new salted hash of `password`.
pub fn hash_password(password: &str, iterations: u32) -> String {
    let salt: [u8; SALT_BYTES] = rand::random();
    let hash = derive(password, &salt, iterations);
    format!(
        "{SCHEME}${iterations}${}${}",
        hex::encode(salt),
        hex::encode(hash)
    )
}

/// True when `password` matches `hash` (constant-time comparison of the derived keys).
pub fn verify_password(password: &str, hash: &str) -> bool {
    let mut parts = hash.split('$');
    let (Some(SCHEME), Some(iterations), Some(salt), Some(expected), None) = (
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
    ) else {
        return false;
    };
    let (Ok(iterations), Ok(salt), Ok(expected)) = (
        iterations.parse::<u32>(),
        hex::decode(salt),
        hex::decode(expected),
    ) else {
        return false;
    };
    if iterations == 0 || expected.len() != HASH_BYTES {
        return false;
    }
    let got = derive(password, &salt, iterations);
    got.iter()
        .zip(&expected)
        .fold(0u8, |acc, (a, b)| acc | (a ^ b))
        == 0
}

/// Parses the file's text; errors name the line.
pub fn parse_users(text: &str, path: &Path) -> Result<Vec<User>, GatewayError> {
    let mut users: Vec<User> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let err = |reason: String| GatewayError::Users {
            path: path.display().to_string(),
            reason: format!("line {}: {reason}", i + 1),
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        let [name, role, hash] = fields[..] else {
            return Err(err("expected `NAME ROLE HASH`".into()));
        };
        let role = Role::parse(role)
            .ok_or_else(|| err(format!("role {role:?}: expected operator or viewer")))?;
        if !hash.starts_with(&format!("{SCHEME}$")) {
            return Err(err(format!(
                "the password must be a {SCHEME} hash (lathe-avc gateway-user add writes one), never plain text"
            )));
        }
        if users.iter().any(|u| u.name == name) {
            return Err(err(format!("user {name:?} appears twice")));
        }
        users.push(User {
            name: name.to_string(),
            role,
            hash: hash.to_string(),
        });
    }
    Ok(users)
}

/// Reads the users file, refusing one that others may read or write (mode & 0o007).
pub fn load_users(path: &Path) -> Result<Vec<User>, GatewayError> {
    use std::os::unix::fs::PermissionsExt;
    let io = |source| GatewayError::Io {
        context: format!("reading the users file {}", path.display()),
        source,
    };
    let mode = std::fs::metadata(path).map_err(io)?.permissions().mode();
    if mode & 0o007 != 0 {
        return Err(GatewayError::Users {
            path: path.display().to_string(),
            reason: format!(
                "mode {:o} lets other users read or write it: chmod 600 (or 640 for a group) first",
                mode & 0o777
            ),
        });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    parse_users(&text, path)
}

/// Adds `user` to the file (or replaces the user of that name), creating it with mode 0600.
pub fn upsert_user(path: &Path, user: &User) -> Result<(), GatewayError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    if user.name.is_empty() || user.name.chars().any(|c| c.is_whitespace() || c == '#') {
        return Err(GatewayError::Users {
            path: path.display().to_string(),
            reason: format!("user name {:?}: no spaces, no '#', not empty", user.name),
        });
    }
    let mut users = if path.exists() {
        load_users(path)?
    } else {
        Vec::new()
    };
    users.retain(|u| u.name != user.name);
    users.push(user.clone());
    let mut text = String::from(
        "# lathe-avc gateway users: NAME ROLE PBKDF2-HASH (lathe-avc gateway-user add NAME)\n",
    );
    for u in &users {
        text.push_str(&format!("{} {} {}\n", u.name, u.role.name(), u.hash));
    }
    let io = |source| GatewayError::Io {
        context: format!("writing the users file {}", path.display()),
        source,
    };
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(io)?;
    f.write_all(text.as_bytes()).map_err(io)?;
    f.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_verify_and_are_salted() {
        let a = hash_password("s3cret", 1000);
        let b = hash_password("s3cret", 1000);
        assert_ne!(a, b, "salted");
        assert!(verify_password("s3cret", &a));
        assert!(!verify_password("s3cret!", &a));
        assert!(!verify_password("s3cret", "s3cret"));
        assert!(!verify_password("", "pbkdf2-sha256$0$00$00"));
    }

    #[test]
    fn the_file_round_trips_and_refuses_others_access_and_plain_text() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("users");
        let user = User {
            name: "alice".into(),
            role: Role::Operator,
            hash: hash_password("pw", 1000),
        };
        upsert_user(&path, &user).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(load_users(&path).unwrap(), vec![user]);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_users(&path).unwrap_err().to_string();
        assert!(e.contains("chmod 600"), "{e}");
        let e = parse_users("bob operator hunter2\n", &path)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 1") && e.contains("never plain text"),
            "{e}"
        );
    }
}
