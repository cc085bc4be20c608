//! The commands socket's own named thread (`commands`): it waits on the
//! SUB socket and stamps every message with its arrival on the spotter's
//! clock the moment it comes, so a trigger that arrives while the main
//! thread is still detecting the previous frame keeps its true arrival
//! time. The beholder's clock offset estimate takes that instant as the
//! exchange's `t2` (the Rays' `captured_unix_ns`); stamped when the main
//! thread got round to the trigger, a spotter busy whenever triggers come
//! would be taken as ahead by half its wait. The messages go on to the
//! main thread over a bounded channel; the thread never blocks on it (a
//! full channel drops the message and counts it).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};

use crate::daemon::unix_ns;

/// Messages waiting for the main thread at most (a few seconds of
/// triggers at 240 Hz with commands between).
const CAPACITY: usize = 1024;

/// How often the thread looks whether it should stop, milliseconds.
const STOP_POLL_MS: i64 = 50;

/// One message as it arrived.
#[derive(Debug)]
pub struct Arrived {
    /// Its bytes.
    pub bytes: Vec<u8>,
    /// When it arrived, spotter clock, nanoseconds since the Unix epoch.
    pub arrived_unix_ns: u64,
}

/// The receiving end of the commands thread.
#[derive(Debug)]
pub struct Inbox {
    rx: Receiver<Arrived>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl Inbox {
    /// Starts the thread on `sub` (connected and subscribed).
    pub fn spawn(sub: zmq::Socket) -> Result<Inbox> {
        let (tx, rx) = sync_channel(CAPACITY);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let (thread_stop, thread_dropped) = (stop.clone(), dropped.clone());
        let thread = std::thread::Builder::new()
            .name("commands".into())
            .spawn(move || {
                while !thread_stop.load(Ordering::Relaxed) {
                    match sub.poll(zmq::POLLIN, STOP_POLL_MS) {
                        Ok(0) | Err(zmq::Error::EINTR) => continue,
                        Ok(_) => {}
                        Err(e) => {
                            tracing::error!(error = %e, "polling the commands socket");
                            return;
                        }
                    }
                    loop {
                        let bytes = match sub.recv_bytes(zmq::DONTWAIT) {
                            Ok(b) => b,
                            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => break,
                            Err(e) => {
                                tracing::error!(error = %e, "receiving from the beholder");
                                return;
                            }
                        };
                        let arrived = Arrived {
                            bytes,
                            arrived_unix_ns: unix_ns(),
                        };
                        match tx.try_send(arrived) {
                            Ok(()) => {}
                            Err(TrySendError::Full(_)) => {
                                thread_dropped.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(TrySendError::Disconnected(_)) => return,
                        }
                    }
                }
            })
            .context("starting the commands thread")?;
        Ok(Inbox {
            rx,
            stop,
            dropped,
            thread: Some(thread),
        })
    }

    /// The next message, waiting up to `wait`; `None` if none came. An
    /// error if the thread has stopped (its socket failed: it said why).
    pub fn next(&self, wait: Duration) -> Result<Option<Arrived>> {
        match self.rx.recv_timeout(wait) {
            Ok(a) => Ok(Some(a)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                anyhow::bail!("the commands socket's thread stopped (see the error above)")
            }
        }
    }

    /// The next message already there, if any.
    pub fn ready(&self) -> Option<Arrived> {
        // Disconnected shows at the next wait.
        self.rx.try_recv().ok()
    }

    /// Messages dropped because the main thread was behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for Inbox {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!("the commands thread panicked");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_is_stamped_when_it_arrives_not_when_it_is_taken_up() {
        let ctx = zmq::Context::new();
        let publisher = ctx.socket(zmq::PUB).unwrap();
        publisher.bind("inproc://inbox-test").unwrap();
        let sub = ctx.socket(zmq::SUB).unwrap();
        sub.set_subscribe(b"").unwrap();
        sub.connect("inproc://inbox-test").unwrap();
        let inbox = Inbox::spawn(sub).unwrap();
        // A subscription takes a moment to reach the publisher: send until
        // the first message comes through.
        let mut sent_ns = 0;
        for _ in 0..200 {
            sent_ns = unix_ns();
            publisher.send(&b"first"[..], 0).unwrap();
            if inbox.next(Duration::from_millis(10)).unwrap().is_some() {
                break;
            }
        }
        assert!(sent_ns > 0);
        while inbox.ready().is_some() {}
        // The main thread is busy for 300 ms while a trigger arrives.
        let sent_ns = unix_ns();
        publisher.send(&b"trigger"[..], 0).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let taken_up_ns = unix_ns();
        let arrived = inbox.next(Duration::from_secs(1)).unwrap().unwrap();
        assert_eq!(arrived.bytes, b"trigger");
        assert!(
            arrived.arrived_unix_ns >= sent_ns,
            "stamped before it was sent"
        );
        assert!(
            taken_up_ns - arrived.arrived_unix_ns >= 200_000_000,
            "stamped when taken up, {} ms after it was sent",
            (arrived.arrived_unix_ns - sent_ns) as f64 * 1e-6
        );
        assert_eq!(inbox.dropped(), 0);
        drop(inbox);
    }
}
