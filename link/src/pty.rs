//! A pseudo-terminal for the simulated board: the simulator keeps the
//! master, the server opens the slave path as if it were the board's USB
//! serial device. The slave is set raw (no echo, no line editing, 8 bits)
//! and held open, so the master keeps working while the server reconnects.

use std::ffi::CStr;
use std::fs::File;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd};
use std::path::{Path, PathBuf};

/// An open pseudo-terminal.
#[derive(Debug)]
pub struct Pty {
    master: File,
    _slave: File,
    path: PathBuf,
}

fn check(r: libc::c_int) -> io::Result<libc::c_int> {
    if r < 0 { Err(io::Error::last_os_error()) } else { Ok(r) }
}

impl Pty {
    /// Opens a new pair; the master is non-blocking.
    pub fn open() -> io::Result<Self> {
        // SAFETY: plain libc calls on a descriptor we own; the buffer outlives ptsname_r.
        unsafe {
            let m = check(libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC | libc::O_NONBLOCK))?;
            let master = File::from_raw_fd(m);
            check(libc::grantpt(m))?;
            check(libc::unlockpt(m))?;
            let mut name = [0 as libc::c_char; 128];
            let r = libc::ptsname_r(m, name.as_mut_ptr(), name.len());
            if r != 0 {
                return Err(io::Error::from_raw_os_error(r));
            }
            let path = PathBuf::from(CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned());
            let slave = std::fs::OpenOptions::new().read(true).write(true).custom_flags_noctty().open(&path)?;
            let mut t: libc::termios = std::mem::zeroed();
            check(libc::tcgetattr(slave.as_raw_fd(), &mut t))?;
            libc::cfmakeraw(&mut t);
            check(libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &t))?;
            Ok(Self { master, _slave: slave, path })
        }
    }

    /// The slave's path (`/dev/pts/N`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The master side.
    pub fn master(&self) -> &File {
        &self.master
    }

    /// Waits up to `timeout_ms` for the master to be readable.
    pub fn wait_readable(&self, timeout_ms: i32) -> io::Result<bool> {
        let mut p = libc::pollfd { fd: self.master.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        let n = unsafe { libc::poll(&mut p, 1, timeout_ms) };
        match n {
            n if n < 0 => {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted { Ok(false) } else { Err(e) }
            }
            0 => Ok(false),
            _ => Ok(p.revents & libc::POLLIN != 0),
        }
    }
}

trait NoCtty {
    fn custom_flags_noctty(&mut self) -> &mut Self;
}

impl NoCtty for std::fs::OpenOptions {
    fn custom_flags_noctty(&mut self) -> &mut Self {
        use std::os::unix::fs::OpenOptionsExt;
        self.custom_flags(libc::O_NOCTTY | libc::O_CLOEXEC)
    }
}

/// Points `link` at `target` atomically (a stable device path across restarts).
pub fn replace_symlink(target: &Path, link: &Path) -> io::Result<()> {
    let tmp = link.with_extension(format!("tmp{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)?;
    std::fs::rename(&tmp, link)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn bytes_cross_the_pair_unchanged() {
        let pty = Pty::open().unwrap();
        let mut slave = std::fs::OpenOptions::new().read(true).write(true).custom_flags_noctty().open(pty.path()).unwrap();
        let all: Vec<u8> = (0..=255u8).collect();
        slave.write_all(&all).unwrap();
        let mut got = vec![];
        while got.len() < all.len() && pty.wait_readable(1000).unwrap() {
            let mut b = [0u8; 512];
            let n = pty.master().read(&mut b).unwrap();
            got.extend_from_slice(&b[..n]);
        }
        assert_eq!(got, all, "raw mode: no translation of CR, NL or control bytes");
    }
}
