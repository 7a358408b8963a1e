//! What the tests of every crate share, with nothing of the rig in it: a
//! free loopback port for a service to listen on, and waiting for a
//! condition with a deadline (never a fixed sleep). `paul-integration`
//! re-exports it; a service's own tests use it without compiling the
//! multi-process test crate (and its OpenCV).

use std::net::TcpListener;
use std::time::{Duration, Instant};

use rand::Rng;

/// A TCP port on 127.0.0.1 that was free a moment ago, never handed out
/// twice by this process. It is drawn below Linux's ephemeral range
/// (32768–60999): a port the kernel gave out for `bind(0)` can be taken a
/// moment later as the local end of some outgoing connection (the rig's
/// peers connect to each other all the time), one below the range cannot.
pub fn free_port() -> u16 {
    use std::collections::HashSet;
    use std::sync::Mutex;
    static GIVEN: Mutex<Option<HashSet<u16>>> = Mutex::new(None);
    let mut given = GIVEN.lock().unwrap_or_else(|e| e.into_inner());
    let given = given.get_or_insert_with(HashSet::new);
    // Random, so that test processes running at once draw different ports.
    let mut rng = rand::thread_rng();
    for _ in 0..10_000 {
        let port = rng.gen_range(20_000..32_000);
        if given.contains(&port) {
            continue;
        }
        if TcpListener::bind(("127.0.0.1", port)).is_ok() {
            given.insert(port);
            return port;
        }
    }
    panic!("no free port on 127.0.0.1 between 20000 and 32000");
}

/// How often [`wait_until`] and [`wait_until_async`] look again.
pub const POLL: Duration = Duration::from_millis(5);

/// Calls `f` every `every` until it returns `Some` or `within` has passed,
/// and returns what it returned last: `None` when the deadline passed first.
/// `f` runs at least once, and once more at the deadline. For conditions
/// that are costly to look at (a `paulctl` run); otherwise [`wait_until`].
pub fn wait_for<T>(
    within: Duration,
    every: Duration,
    mut f: impl FnMut() -> Option<T>,
) -> Option<T> {
    let deadline = Instant::now() + within;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        let now = Instant::now();
        if now >= deadline {
            return None;
        }
        std::thread::sleep(every.min(deadline - now));
    }
}

/// Waits until `cond` holds, looking every [`POLL`], for at most `within`;
/// whether it held. Assert on the result with a message that says what was
/// awaited:
///
/// ```ignore
/// assert!(wait_until(Duration::from_secs(2), || done()), "the valve closes");
/// ```
pub fn wait_until(within: Duration, mut cond: impl FnMut() -> bool) -> bool {
    wait_for(within, POLL, || cond().then_some(())).is_some()
}

/// [`wait_until`] for async tests: sleeps on tokio's clock between looks, so
/// the runtime's workers stay free for the code under test.
pub async fn wait_until_async(within: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + within;
    loop {
        if cond() {
            return true;
        }
        let now = Instant::now();
        if now >= deadline {
            return false;
        }
        tokio::time::sleep(POLL.min(deadline - now)).await;
    }
}
