//! A server on a std thread of its own: one current-thread tokio runtime, run until told to
//! stop. The OSC server, the live view and the study's rating page are each one; none of them
//! shares a runtime with another, so a slow one never holds up the rest.

use std::future::Future;
use std::io;
use std::thread::JoinHandle;

use tokio::runtime::Runtime;
use tokio::sync::oneshot;

/// The running thread; [`ServerThread::stop`] (or dropping it) ends it and waits for it.
#[derive(Debug)]
pub struct ServerThread {
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl ServerThread {
    /// Run `serve` on `runtime` on a thread named `name`. `serve` gets the receiver that fires
    /// when the thread is to stop, and returns when it has. The runtime is built by the caller,
    /// which may bind its sockets on it before (to report a binding error itself).
    pub fn spawn<F, Fut>(name: &str, runtime: Runtime, serve: F) -> io::Result<ServerThread>
    where
        F: FnOnce(oneshot::Receiver<()>) -> Fut + Send + 'static,
        Fut: Future<Output = ()>,
    {
        let (stop, stopped) = oneshot::channel();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || runtime.block_on(serve(stopped)))?;
        Ok(ServerThread {
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// Tell the server to stop and wait for its thread.
    pub fn stop(mut self) {
        self.stop_and_join();
    }

    fn stop_and_join(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for ServerThread {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    use super::*;

    #[test]
    fn the_server_runs_until_stopped_and_stop_waits_for_it() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let ended = Arc::new(AtomicBool::new(false));
        let e = ended.clone();
        let t = ServerThread::spawn("test-server", runtime, move |stopped| async move {
            let _ = stopped.await;
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            e.store(true, Ordering::SeqCst);
        })
        .unwrap();
        assert!(!ended.load(Ordering::SeqCst));
        t.stop();
        assert!(
            ended.load(Ordering::SeqCst),
            "stop returned before the server ended"
        );
    }
}
