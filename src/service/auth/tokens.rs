//! The tokens file: one `ROLE sha256:HEX [LABEL…]` line per token, parsed
//! strictly (a bad line is named, and a file with one keeps the old
//! tokens), hashed so that a copy of the file lets nobody in, and
//! reloadable while the server runs.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, PoisonError, RwLock};

use base64::Engine as _;
use subtle::ConstantTimeEq;

use super::{Caller, Role};
use crate::digest::Digest;

/// One line of the tokens file: `ROLE sha256:HEX [LABEL…]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenEntry {
    pub role: Role,
    /// SHA-256 of the token.
    pub hash: Digest,
    /// Whose token it is, for people and logs; may be empty.
    pub label: String,
}

impl TokenEntry {
    /// The entry for `token` (which it does not keep).
    #[must_use]
    pub fn new(role: Role, token: &str, label: &str) -> Self {
        Self { role, hash: Digest::of(token.as_bytes()), label: label.trim().to_string() }
    }
}

impl fmt::Display for TokenEntry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} sha256:{}", self.role, self.hash)?;
        if !self.label.is_empty() {
            write!(f, " {}", self.label)?;
        }
        Ok(())
    }
}

/// A line of a tokens file that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct BadLine {
    /// 1-based.
    pub line: usize,
    pub reason: String,
}

/// Why a tokens file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokensError {
    #[error("reading the tokens file {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("tokens file {}, {bad}", path.display())]
    Parse { path: PathBuf, bad: BadLine },
}

/// The entries of a tokens file's text. Blank lines and lines starting
/// with `#` are skipped; the label is the rest of the line.
///
/// # Errors
/// The first line that is not `ROLE sha256:HEX [LABEL]`, or that repeats
/// an earlier line's token.
pub fn parse_tokens(text: &str) -> Result<Vec<TokenEntry>, BadLine> {
    let mut entries: Vec<(usize, TokenEntry)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.trim();
        if content.is_empty() || content.starts_with('#') {
            continue;
        }
        let bad = |reason: String| BadLine { line, reason };
        let (role, rest) = first_word(content);
        let (hash, label) = first_word(rest);
        if hash.is_empty() {
            return Err(bad("expected `ROLE sha256:HEX [LABEL]`".into()));
        }
        let role = role.parse().map_err(bad)?;
        let hash = hash
            .strip_prefix("sha256:")
            .and_then(Digest::from_hex)
            .ok_or_else(|| bad(format!("{hash:?} is not `sha256:` and 64 hex digits")))?;
        if let Some((earlier, _)) = entries.iter().find(|(_, e)| e.hash == hash) {
            return Err(bad(format!("the same token as line {earlier}")));
        }
        entries.push((line, TokenEntry { role, hash, label: label.to_string() }));
    }
    Ok(entries.into_iter().map(|(_, e)| e).collect())
}

fn first_word(s: &str) -> (&str, &str) {
    s.split_once(char::is_whitespace).map_or((s, ""), |(word, rest)| (word, rest.trim()))
}

/// A fresh token: `mct_` and 32 bytes from the OS's RNG, base64url.
///
/// # Errors
/// The OS has no randomness to give.
pub fn new_token() -> Result<String, getrandom::Error> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)?;
    Ok(format!("mct_{}", base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)))
}

/// How many tokens of each role a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RoleCounts {
    pub read: usize,
    pub write: usize,
    pub admin: usize,
}

impl RoleCounts {
    fn of(entries: &[TokenEntry]) -> Self {
        let count = |role| entries.iter().filter(|e| e.role == role).count();
        Self { read: count(Role::Read), write: count(Role::Write), admin: count(Role::Admin) }
    }

    #[must_use]
    pub fn total(&self) -> usize {
        self.read + self.write + self.admin
    }
}

impl fmt::Display for RoleCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} read, {} write, {} admin", self.read, self.write, self.admin)
    }
}

/// The tokens of one file, shared by every connection and swapped whole
/// on [`reload`](Self::reload).
#[derive(Clone)]
pub struct Tokens {
    path: Arc<Path>,
    // Readers clone the inner Arc and let go at once, so a reload never
    // waits on a call and a call never sees half a file.
    entries: Arc<RwLock<Arc<[TokenEntry]>>>,
}

impl Tokens {
    /// Reads the tokens file at `path`.
    ///
    /// # Errors
    /// The file cannot be read or has a bad line.
    pub fn load(path: impl Into<PathBuf>) -> Result<Self, TokensError> {
        let path: Arc<Path> = path.into().into();
        let entries = read(&path)?;
        Ok(Self { path, entries: Arc::new(RwLock::new(entries.into())) })
    }

    /// Reads the file again and swaps in its tokens.
    ///
    /// # Errors
    /// As [`load`](Self::load); the tokens in use stay as they were.
    pub fn reload(&self) -> Result<RoleCounts, TokensError> {
        let entries = read(&self.path)?;
        let counts = RoleCounts::of(&entries);
        *self.entries.write().unwrap_or_else(PoisonError::into_inner) = entries.into();
        Ok(counts)
    }

    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    #[must_use]
    pub fn counts(&self) -> RoleCounts {
        RoleCounts::of(&self.current())
    }

    /// Who holds `token`, if anyone. Every stored hash is compared in
    /// constant time, so the answer's timing tells nothing of the hashes.
    #[must_use]
    pub fn check(&self, token: &str) -> Option<Caller> {
        let presented = Digest::of(token.as_bytes());
        let entries = self.current();
        let mut found = None;
        for entry in entries.iter() {
            if bool::from(entry.hash.0.ct_eq(&presented.0)) {
                found = Some(Caller {
                    role: entry.role,
                    label: entry.label.clone(),
                    token: entry.hash,
                });
            }
        }
        found
    }

    fn current(&self) -> Arc<[TokenEntry]> {
        Arc::clone(&self.entries.read().unwrap_or_else(PoisonError::into_inner))
    }
}

impl fmt::Debug for Tokens {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Tokens({}: {})", self.path.display(), self.counts())
    }
}

fn read(path: &Path) -> Result<Vec<TokenEntry>, TokensError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| TokensError::Read { path: path.to_path_buf(), source })?;
    parse_tokens(&text).map_err(|bad| TokensError::Parse { path: path.to_path_buf(), bad })
}

#[cfg(test)]
mod tests {
    use super::super::tests::HASH;
    use super::*;

    #[test]
    fn parses_roles_hashes_labels_comments_and_blanks() {
        let text = format!("# who may call\n\nread {HASH}\n  admin\t{}  ops team  \n", &HASH);
        let err = parse_tokens(&text).unwrap_err();
        assert_eq!(err, BadLine { line: 4, reason: "the same token as line 3".into() });
        let other = format!("sha256:{}", Digest::of(b"other").hex());
        let text = format!("# who may call\n\nread {HASH}\n  admin\t{other}  ops team  \n");
        let entries = parse_tokens(&text).unwrap();
        assert_eq!(entries.len(), 2);
        assert_eq!(entries[0], TokenEntry::new(Role::Read, "test", ""));
        assert_eq!(entries[1].role, Role::Admin);
        assert_eq!(entries[1].label, "ops team");
    }
    #[test]
    fn bad_lines_are_named() {
        let cases = [
            ("read\n", 1, "expected `ROLE sha256:HEX [LABEL]`"),
            ("\nroot sha256:00\n", 2, "unknown role \"root\" (read, write or admin)"),
            ("write sha256:abc\n", 1, "\"sha256:abc\" is not `sha256:` and 64 hex digits"),
            ("write 9f86d081\n", 1, "\"9f86d081\" is not `sha256:` and 64 hex digits"),
        ];
        for (text, line, reason) in cases {
            assert_eq!(
                parse_tokens(text),
                Err(BadLine { line, reason: reason.into() }),
                "{text:?}"
            );
        }
    }
    #[test]
    fn an_entry_line_parses_back_without_the_token() {
        let token = new_token().unwrap();
        assert!(token.starts_with("mct_") && token.len() == 4 + 43, "{token}");
        assert_ne!(token, new_token().unwrap());
        let entry = TokenEntry::new(Role::Write, &token, " sim rig 3 ");
        let line = entry.to_string();
        assert!(!line.contains(&token[4..]), "{line}");
        assert_eq!(parse_tokens(&line).unwrap(), vec![entry]);
    }
    #[test]
    fn reload_swaps_tokens_and_keeps_them_on_a_bad_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens");
        std::fs::write(&path, format!("{}\n", TokenEntry::new(Role::Read, "old", "a"))).unwrap();
        let tokens = Tokens::load(&path).unwrap();
        let old = Caller { role: Role::Read, label: "a".into(), token: Digest::of(b"old") };
        assert_eq!(tokens.check("old"), Some(old));
        assert_eq!(tokens.check("new"), None);

        std::fs::write(&path, format!("{}\n", TokenEntry::new(Role::Admin, "new", ""))).unwrap();
        let counts = tokens.reload().unwrap();
        assert_eq!(counts, RoleCounts { read: 0, write: 0, admin: 1 });
        assert_eq!(tokens.check("old"), None);
        assert_eq!(tokens.check("new").map(|c| c.role), Some(Role::Admin));

        std::fs::write(&path, "admin sha256:nothex\n").unwrap();
        let err = tokens.reload().unwrap_err();
        assert!(
            err.to_string()
                .ends_with("line 1: \"sha256:nothex\" is not `sha256:` and 64 hex digits"),
            "{err}"
        );
        assert_eq!(tokens.check("new").map(|c| c.role), Some(Role::Admin), "the old tokens stay");
    }
}
