//! Node processes of a graph, as `haltere launch` and `haltere fly --graph`
//! run them: found next to the `haltere` binary (else on `PATH`), their
//! output read line by line and handed to a sink (with the last lines kept
//! for error messages), stopped with SIGINT and, after a grace period,
//! SIGKILL. On Linux every node also gets SIGKILL when `haltere` itself dies
//! (`PR_SET_PDEATHSIG`), so no node outlives a killed launcher.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Lines of each node's output kept for error messages.
const TAIL_LINES: usize = 40;

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// From now on SIGINT and SIGTERM only set the flag [`stop_requested`]
/// reads (the caller stops its nodes and exits).
pub fn install_stop_handler() {
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_stop_handler`].
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// The executable `name`: next to `haltere` when it is there (a cargo
/// build puts every binary of the workspace into one directory), else the
/// bare name, looked up on `PATH`.
pub fn executable(name: &str) -> PathBuf {
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        let p = dir.join(name);
        if p.is_file() {
            return p;
        }
    }
    PathBuf::from(name)
}

/// Where a node's output line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Stdout,
    Stderr,
}

/// Receives every output line: (node name, line, stream).
pub type LineSink = Arc<dyn Fn(&str, &str, Stream) + Send + Sync>;

/// The default sink: `[node] line` on the stream the line came from.
pub fn prefixing_sink() -> LineSink {
    Arc::new(|name, line, stream| {
        use std::io::Write;
        match stream {
            Stream::Stdout => {
                let _ = writeln!(std::io::stdout().lock(), "[{name}] {line}");
            }
            Stream::Stderr => {
                let _ = writeln!(std::io::stderr().lock(), "[{name}] {line}");
            }
        }
    })
}

struct NodeProc {
    name: String,
    child: Child,
    status: Option<ExitStatus>,
    tail: Arc<Mutex<VecDeque<String>>>,
    pumps: Vec<JoinHandle<()>>,
}

/// How a node ended when it was stopped.
#[derive(Debug, Clone, Copy)]
pub enum Stopped {
    /// It exited (by itself or on SIGINT) with this status.
    Exited(ExitStatus),
    /// It ignored SIGINT for the grace period and was killed.
    Killed,
}

/// A set of running node processes; every one still running is killed on
/// drop.
pub struct NodeSet {
    procs: Vec<NodeProc>,
    sink: LineSink,
}

impl NodeSet {
    pub fn new(sink: LineSink) -> Self {
        Self {
            procs: Vec::new(),
            sink,
        }
    }

    /// Starts `cmd` as node `name` (stdin closed, stdout and stderr piped to
    /// the sink); returns its pid.
    pub fn spawn(&mut self, name: &str, mut cmd: Command) -> std::io::Result<u32> {
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        #[cfg(target_os = "linux")]
        {
            use std::os::unix::process::CommandExt;
            // SAFETY: prctl is async-signal-safe; nothing else runs between
            // fork and exec.
            unsafe {
                cmd.pre_exec(|| {
                    libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                    Ok(())
                });
            }
        }
        let mut child = cmd.spawn()?;
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let mut pumps = Vec::new();
        if let Some(out) = child.stdout.take() {
            pumps.push(self.pump(name, out, Stream::Stdout, &tail));
        }
        if let Some(err) = child.stderr.take() {
            pumps.push(self.pump(name, err, Stream::Stderr, &tail));
        }
        let pid = child.id();
        self.procs.push(NodeProc {
            name: name.to_owned(),
            child,
            status: None,
            tail,
            pumps,
        });
        Ok(pid)
    }

    fn pump(
        &self,
        name: &str,
        stream: impl std::io::Read + Send + 'static,
        which: Stream,
        tail: &Arc<Mutex<VecDeque<String>>>,
    ) -> JoinHandle<()> {
        let (name, sink, tail) = (name.to_owned(), self.sink.clone(), tail.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                sink(&name, &line, which);
                if let Ok(mut t) = tail.lock() {
                    if t.len() == TAIL_LINES {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        })
    }

    /// Starts `cmd` as node `name` again, in place of its exited process
    /// (whose output pumps are joined first, so its lines come before the
    /// new ones); returns the new pid. The node must have exited.
    pub fn respawn(&mut self, name: &str, cmd: Command) -> std::io::Result<u32> {
        if let Some(i) = self
            .procs
            .iter()
            .position(|p| p.name == name && p.status.is_some())
        {
            let mut old = self.procs.remove(i);
            for h in old.pumps.drain(..) {
                let _ = h.join();
            }
        }
        self.spawn(name, cmd)
    }

    /// Polls every node; the newly exited ones with their status.
    pub fn poll_exits(&mut self) -> Vec<(String, ExitStatus)> {
        let mut out = Vec::new();
        for p in &mut self.procs {
            if p.status.is_none() {
                if let Ok(Some(s)) = p.child.try_wait() {
                    p.status = Some(s);
                    out.push((p.name.clone(), s));
                }
            }
        }
        out
    }

    /// The last lines node `name` wrote (after its output ended, all of them
    /// up to [`TAIL_LINES`]).
    pub fn tail(&self, name: &str) -> Vec<String> {
        self.procs
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| p.tail.lock().ok().map(|t| t.iter().cloned().collect()))
            .unwrap_or_default()
    }

    /// Sends SIGINT to every running node, waits up to `grace` for all of
    /// them, kills the rest; every node's end, in start order. The output
    /// pumps are drained before this returns.
    pub fn stop(&mut self, grace: Duration) -> Vec<(String, Stopped)> {
        for p in &self.procs {
            if p.status.is_none() {
                // SAFETY: plain kill(2) on a child we have not reaped.
                unsafe {
                    libc::kill(p.child.id() as libc::pid_t, libc::SIGINT);
                }
            }
        }
        let deadline = Instant::now() + grace;
        let mut out = Vec::new();
        for p in &mut self.procs {
            let end = loop {
                if let Some(s) = p.status {
                    break Stopped::Exited(s);
                }
                if let Ok(Some(s)) = p.child.try_wait() {
                    p.status = Some(s);
                    break Stopped::Exited(s);
                }
                if Instant::now() > deadline {
                    let _ = p.child.kill();
                    p.status = p.child.wait().ok();
                    break Stopped::Killed;
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            for h in p.pumps.drain(..) {
                let _ = h.join();
            }
            out.push((p.name.clone(), end));
        }
        out
    }
}

impl Drop for NodeSet {
    fn drop(&mut self) {
        for p in &mut self.procs {
            if p.status.is_none() {
                let _ = p.child.kill();
                let _ = p.child.wait();
            }
        }
    }
}

/// `code 3` or `signal 9`, for messages.
pub fn describe(s: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => s.to_string(),
    }
}
