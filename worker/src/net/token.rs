//! The shared token a coordinator requires of its workers, resolved the same
//! way by both binaries.

use std::path::Path;

/// Environment variable holding the shared token (both binaries).
pub const TOKEN_ENV: &str = "ENTROPY_TREE_TOKEN";

/// The shared token from `--token`, else the first line of `--token-file`,
/// else `$ENTROPY_TREE_TOKEN`; an empty token counts as none.
pub fn resolve_token(flag: Option<&str>, file: Option<&Path>) -> Result<Option<String>, String> {
    let token = match (flag, file) {
        (Some(t), _) => Some(t.to_string()),
        (None, Some(f)) => {
            let s = std::fs::read_to_string(f).map_err(|e| format!("cannot read --token-file {}: {e}", f.display()))?;
            Some(s.lines().next().unwrap_or("").trim().to_string())
        }
        (None, None) => std::env::var(TOKEN_ENV).ok(),
    };
    Ok(token.filter(|t| !t.is_empty()))
}
