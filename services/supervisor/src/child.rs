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

/// This process's own executable, as a path that stays valid when the file is replaced (a
/// rebuild during a run): children started from it run the very build their parent runs, so
/// every process of a pipeline agrees on the message contract.
pub fn own_executable() -> PathBuf {
    let proc_self = PathBuf::from("/proc/self/exe");
    if proc_self.exists() {
        return proc_self;
    }
    std::env::current_exe().unwrap_or_else(|_| PathBuf::from("pixelnav"))
}

/// `command` is the supervisor's own executable (by file name): that build, via
/// [`own_executable`]; else the file of that name next to the supervisor's executable if it
/// exists; else as given (PATH).
pub fn resolve_command(command: &str) -> PathBuf {
    let exe = std::env::current_exe().ok();
    let own_name = exe.as_ref().and_then(|e| e.file_name()).map(|n| {
        n.to_string_lossy()
            .trim_end_matches(" (deleted)")
            .to_string()
    });
    if own_name.as_deref() == Some(command) {
        return own_executable();
    }
    if !command.contains('/')
        && let Some(dir) = exe.and_then(|e| e.parent().map(|p| p.to_path_buf()))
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
        // The supervisor's domain is its services' (a service's own env may still say otherwise).
        if let Ok(Some(d)) = pixelnav_bus::domain() {
            cmd.env(pixelnav_bus::DOMAIN_ENV, d);
        }
        cmd.args(&def.args)
            .envs(&def.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let cpus = match def.cpus.as_slice() {
            [] => None,
            cpus => Some(pixelnav_host_tuning::CpuSet::new(cpus).map_err(std::io::Error::other)?),
        };
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                // Die with the supervisor, and keep terminal signals (Ctrl-C) away from the
                // children: the supervisor stops them itself, in order.
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                libc::setpgid(0, 0);
                match &cpus {
                    Some(set) => set.apply_to_current_process(),
                    None => Ok(()),
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_own_executable_is_started_as_this_very_build() {
        let me = std::env::current_exe().unwrap();
        let name = me.file_name().unwrap().to_str().unwrap();
        assert_eq!(resolve_command(name), PathBuf::from("/proc/self/exe"));
        // /proc/self/exe of a child is the child's own image: the same file as ours.
        let out = Command::new(own_executable())
            .arg("--list")
            .output()
            .unwrap();
        assert!(out.status.success());
        assert_eq!(resolve_command("sh"), PathBuf::from("sh"), "others: PATH");
    }
}
