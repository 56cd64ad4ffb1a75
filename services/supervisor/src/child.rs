//! A supervised child process: started in its own process group, told to die with the
//! supervisor (PR_SET_PDEATHSIG), its output forwarded with a name prefix and the last stderr
//! lines kept for error reports.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};

use crate::config::ServiceDef;

pub struct ChildProcess {
    pub child: Child,
    pub pid: i32,
    pub stderr_tail: Arc<Mutex<VecDeque<String>>>,
}

/// `command` next to the supervisor's executable if such a file exists, else as given (PATH).
pub fn resolve_command(command: &str) -> PathBuf {
    if !command.contains('/')
        && let Some(dir) = std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|p| p.to_path_buf()))
    {
        let candidate = dir.join(command);
        if candidate.is_file() {
            return candidate;
        }
    }
    PathBuf::from(command)
}

impl ChildProcess {
    pub fn spawn(
        def: &ServiceDef,
        label: &str,
        keep_lines: usize,
    ) -> std::io::Result<ChildProcess> {
        let mut cmd = Command::new(resolve_command(&def.command));
        cmd.args(&def.args)
            .envs(&def.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                // Die with the supervisor, and keep terminal signals (Ctrl-C) away from the
                // children: the supervisor stops them itself, in order.
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                libc::setpgid(0, 0);
                Ok(())
            });
        }
        let mut child = cmd.spawn()?;
        let pid = child.id() as i32;
        let tail = Arc::new(Mutex::new(VecDeque::with_capacity(keep_lines)));
        let out = child.stdout.take().expect("piped stdout");
        let err = child.stderr.take().expect("piped stderr");
        let name = label.to_string();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                eprintln!("[{name}] {line}");
            }
        });
        let name = label.to_string();
        let t = tail.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                eprintln!("[{name}] {line}");
                let mut q = t.lock().expect("stderr tail");
                if q.len() == keep_lines.max(1) {
                    q.pop_front();
                }
                q.push_back(line);
            }
        });
        Ok(ChildProcess {
            child,
            pid,
            stderr_tail: tail,
        })
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: a signal to our own child.
        unsafe {
            libc::kill(self.pid, sig);
        }
    }

    pub fn tail(&self) -> Vec<String> {
        self.stderr_tail
            .lock()
            .expect("stderr tail")
            .iter()
            .cloned()
            .collect()
    }
}
