//! What every request passes before it is served: the `Host` it names (against DNS rebinding),
//! the WebSocket's `Origin` (a page of another site must not operate, even with the token),
//! throttling of wrong operator tokens per client address, and the security headers every
//! response carries.

use axum::http::{HeaderMap, HeaderValue, header};
use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

/// Wrong tokens from one address within [`FAILURE_WINDOW`] before it is blocked.
pub(crate) const MAX_FAILURES: u32 = 5;
/// The window failures are counted in.
pub(crate) const FAILURE_WINDOW: Duration = Duration::from_secs(60);
/// How long an address that sent too many wrong tokens is refused.
pub(crate) const BLOCK_FOR: Duration = Duration::from_secs(30);
/// Addresses remembered at most (the oldest entries go first).
const MAX_TRACKED: usize = 4096;

/// The hosts and origins the console answers to.
#[derive(Clone, Debug)]
pub(crate) struct Allowed {
    /// Host names (lower case, without port) besides IP literals and `localhost`.
    hosts: Vec<String>,
    /// Origins (`scheme://host[:port]`, lower case) besides the console's own.
    origins: Vec<String>,
}

impl Allowed {
    /// The configured names, plus this machine's host name (and `NAME.local`).
    pub(crate) fn new(hosts: &[String], origins: &[String]) -> Allowed {
        let mut all: Vec<String> = hosts.iter().map(|h| h.to_ascii_lowercase()).collect();
        if let Ok(name) = std::fs::read_to_string("/proc/sys/kernel/hostname") {
            let name = name.trim().to_ascii_lowercase();
            if !name.is_empty() {
                all.push(format!("{name}.local"));
                all.push(name);
            }
        }
        Allowed {
            hosts: all,
            origins: origins.iter().map(|o| o.to_ascii_lowercase()).collect(),
        }
    }

    /// Whether a request's `Host` header names this console: an IP address (which DNS
    /// rebinding cannot produce), `localhost`, this machine's name or a configured one.
    pub(crate) fn host(&self, host: &str) -> bool {
        let name = host_name(host).to_ascii_lowercase();
        name.parse::<IpAddr>().is_ok()
            || name == "localhost"
            || name.ends_with(".localhost")
            || self.hosts.contains(&name)
    }

    /// Whether a WebSocket's `Origin` may connect: absent (not a browser), the console's own
    /// origin (`scheme://HOST` of the request), or a configured one.
    pub(crate) fn origin(&self, origin: Option<&str>, host: &str, tls: bool) -> bool {
        let Some(origin) = origin else {
            return true;
        };
        let origin = origin.to_ascii_lowercase();
        let scheme = if tls { "https" } else { "http" };
        origin == format!("{scheme}://{}", host.to_ascii_lowercase())
            || self.origins.contains(&origin)
    }
}

/// The host part of a `Host` header value: without the port, IPv6 brackets removed.
fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or(rest);
    }
    match host.rsplit_once(':') {
        Some((name, port)) if port.chars().all(|c| c.is_ascii_digit()) => name,
        _ => host,
    }
}

/// Wrong operator tokens per client address.
#[derive(Debug, Default)]
pub(crate) struct Failures {
    by_address: Mutex<HashMap<IpAddr, Record>>,
}

#[derive(Clone, Copy, Debug)]
struct Record {
    first: Instant,
    count: u32,
    blocked_until: Option<Instant>,
}

impl Failures {
    /// `Err(seconds left)` while `ip` is blocked.
    pub(crate) fn check(&self, ip: IpAddr) -> Result<(), u64> {
        let map = self
            .by_address
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        match map.get(&ip).and_then(|r| r.blocked_until) {
            Some(until) if until > Instant::now() => Err((until - Instant::now()).as_secs().max(1)),
            _ => Ok(()),
        }
    }

    /// Counts a wrong token from `ip`; returns the failures in the window.
    pub(crate) fn fail(&self, ip: IpAddr) -> u32 {
        let now = Instant::now();
        let mut map = self
            .by_address
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if map.len() >= MAX_TRACKED && !map.contains_key(&ip) {
            map.retain(|_, r| r.blocked_until.is_some_and(|u| u > now));
            if map.len() >= MAX_TRACKED
                && let Some(oldest) = map.iter().min_by_key(|(_, r)| r.first).map(|(k, _)| *k)
            {
                map.remove(&oldest);
            }
        }
        let r = map.entry(ip).or_insert(Record {
            first: now,
            count: 0,
            blocked_until: None,
        });
        if now.duration_since(r.first) > FAILURE_WINDOW {
            *r = Record {
                first: now,
                count: 0,
                blocked_until: None,
            };
        }
        r.count += 1;
        if r.count >= MAX_FAILURES {
            r.blocked_until = Some(now + BLOCK_FOR);
        }
        r.count
    }

    /// Forgets `ip`'s failures (a right token).
    pub(crate) fn succeed(&self, ip: IpAddr) {
        self.by_address
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(&ip);
    }
}

/// The Content-Security-Policy of the console: its own scripts (and the one inline import
/// map, by hash), styles, WebSocket and workers only; never framed.
pub(crate) fn content_security_policy(inline_script_hashes: &[String]) -> String {
    let hashes: String = inline_script_hashes
        .iter()
        .map(|h| format!(" 'sha256-{h}'"))
        .collect();
    format!(
        "default-src 'self'; script-src 'self'{hashes}; style-src 'self' 'unsafe-inline'; \
         img-src 'self' data: blob:; connect-src 'self'; worker-src 'self' blob:; \
         object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    )
}

/// Adds the security headers to a response.
pub(crate) fn add_security_headers(headers: &mut HeaderMap, csp: &HeaderValue) {
    headers.insert(header::CONTENT_SECURITY_POLICY, csp.clone());
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    headers.insert(
        "cross-origin-opener-policy",
        HeaderValue::from_static("same-origin"),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_that_dns_rebinding_could_produce_are_refused() {
        let a = Allowed::new(&["robots.lab".into()], &["https://ops.lab".into()]);
        for ok in [
            "127.0.0.1:8080",
            "[::1]:8080",
            "10.0.0.7",
            "localhost:8080",
            "robots.lab:8080",
            "ROBOTS.LAB",
        ] {
            assert!(a.host(ok), "{ok}");
        }
        for bad in ["evil.example:8080", "robots.lab.evil.example", ""] {
            assert!(!a.host(bad), "{bad}");
        }
    }

    #[test]
    fn only_the_console_own_origin_or_a_configured_one_may_open_a_websocket() {
        let a = Allowed::new(&[], &["https://ops.lab".into()]);
        assert!(a.origin(None, "10.0.0.7:8080", false), "not a browser");
        assert!(a.origin(Some("http://10.0.0.7:8080"), "10.0.0.7:8080", false));
        assert!(!a.origin(Some("https://10.0.0.7:8080"), "10.0.0.7:8080", false));
        assert!(a.origin(Some("https://ops.lab"), "10.0.0.7:8080", false));
        assert!(!a.origin(Some("http://evil.example"), "10.0.0.7:8080", false));
        assert!(!a.origin(Some("null"), "10.0.0.7:8080", false));
    }

    #[test]
    fn wrong_tokens_block_an_address_for_a_while() {
        let f = Failures::default();
        let ip: IpAddr = [10, 0, 0, 9].into();
        for n in 1..MAX_FAILURES {
            assert_eq!(f.fail(ip), n);
            assert!(f.check(ip).is_ok());
        }
        f.fail(ip);
        assert!(f.check(ip).is_err(), "blocked after {MAX_FAILURES}");
        assert!(f.check([10, 0, 0, 8].into()).is_ok(), "others are not");
        f.succeed(ip);
        assert!(f.check(ip).is_ok());
    }
}
