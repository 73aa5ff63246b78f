//! The PSoC link on a pseudo-terminal: the host opens the slave path exactly
//! as it opens /dev/ttyACM0. The emulator holds the master and also keeps the
//! slave open, so a host closing and reopening the port loses nothing. An
//! optional stable symlink points at the current slave, so a disconnect can
//! close this pty and a new one can appear behind the same path.
use std::io;
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::pty::openpty;
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

pub struct PtyLink {
    master: OwnedFd,
    _slave: OwnedFd,
    path: PathBuf,
    symlink: Option<PathBuf>,
}

fn to_io(e: nix::Error) -> io::Error {
    io::Error::from_raw_os_error(e as i32)
}

impl PtyLink {
    /// Open a raw-mode pty; with `symlink`, (re)point that path at its slave.
    pub fn open(symlink: Option<&Path>) -> io::Result<PtyLink> {
        let pty = openpty(None, None).map_err(to_io)?;
        // Raw: no echo, no line discipline, 8-bit clean (a CDC-ACM port is).
        let mut tio = tcgetattr(&pty.slave).map_err(to_io)?;
        cfmakeraw(&mut tio);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &tio).map_err(to_io)?;
        let flags = OFlag::from_bits_truncate(
            fcntl(pty.master.as_raw_fd(), FcntlArg::F_GETFL).map_err(to_io)?,
        );
        fcntl(
            pty.master.as_raw_fd(),
            FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK),
        )
        .map_err(to_io)?;
        let path = std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd()))?;
        if let Some(link) = symlink {
            // Atomic replace: a host polling the path never sees it missing.
            let tmp = link.with_extension(format!("tmp{}", std::process::id()));
            let _ = std::fs::remove_file(&tmp);
            std::os::unix::fs::symlink(&path, &tmp)?;
            std::fs::rename(&tmp, link)?;
        }
        Ok(PtyLink {
            master: pty.master,
            _slave: pty.slave,
            path,
            symlink: symlink.map(Path::to_path_buf),
        })
    }

    /// The slave's device path (`/dev/pts/N`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The stable symlink, if one was asked for.
    pub fn symlink(&self) -> Option<&Path> {
        self.symlink.as_deref()
    }

    pub fn fd(&self) -> BorrowedFd<'_> {
        self.master.as_fd()
    }

    /// Read what the host wrote; 0 when nothing is waiting.
    pub fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match nix::unistd::read(self.master.as_raw_fd(), buf) {
            Ok(n) => Ok(n),
            Err(nix::Error::EAGAIN) => Ok(0),
            Err(e) => Err(to_io(e)),
        }
    }

    /// Write as much as the pty takes now; returns how many bytes went.
    pub fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        match nix::unistd::write(&self.master, bytes) {
            Ok(n) => Ok(n),
            Err(nix::Error::EAGAIN) => Ok(0),
            Err(e) => Err(to_io(e)),
        }
    }

    /// Close the pty, leaving the symlink to be repointed by the next one
    /// (a host opening it in between gets "no such device", as after an unplug).
    pub fn close(self) {
        drop(self);
    }
}
