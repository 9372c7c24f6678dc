//! How the binaries print an error: the message and the causes it does not already show.

/// The error and its causes (`source()` chain) joined by `: `, leaving out a cause whose text
/// the message so far already contains. Many messages embed their source (`"{path}:
/// {source}"`) so that `to_string()` alone says everything; printing the whole chain as
/// well would say it twice.
pub fn describe_error(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("shards/a.toml: {source}")]
    struct Embeds {
        source: std::io::Error,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("reading the config")]
    struct Wraps(#[source] std::io::Error);

    #[test]
    fn causes_are_shown_once() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        assert_eq!(describe_error(&Embeds { source: io() }), "shards/a.toml: no such file");
        assert_eq!(describe_error(&Wraps(io())), "reading the config: no such file");
    }
}
