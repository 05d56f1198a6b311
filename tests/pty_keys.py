"""Run a command on a pty of its own inside a real terminal, passing the terminal's bytes
through both ways, and also the bytes written to a FIFO: keys for a terminal that ignores
synthetic X events (xterm). The command's pid goes into PIDFILE (for its CPU time); the bytes it has written to the
terminal so far, and the pictures (sixel or kitty images begun), go into PIDFILE.bytes as
"BYTES PICTURES" (twice a second, while it writes).

    python tests/pty_keys.py FIFO PIDFILE -- COMMAND...
"""

from __future__ import annotations

import fcntl
import os
import pty
import select
import sys
import termios
import time
import tty

PICTURE_STARTS = (b"\x1bP0;0;0q", b"\x1b_Ga=T")  # a sixel picture, a kitty transmit-and-show


def main() -> None:
    fifo, pidfile, sep, *command = sys.argv[1:]
    assert sep == "--" and command, __doc__
    size = fcntl.ioctl(0, termios.TIOCGWINSZ, b"\0" * 8)
    pid, master = pty.fork()
    if pid == 0:
        os.execvp(command[0], command)
    fcntl.ioctl(master, termios.TIOCSWINSZ, size)  # before the child's Python has started
    with open(pidfile, "w") as f:
        f.write(str(pid))
    tty.setraw(0)
    keys = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)
    written, pictures, told, told_at = 0, 0, -1, 0.0
    tail = b""  # the end of the last read: a picture's start can be cut in two
    while True:
        ready, _, _ = select.select([0, master, keys], [], [], 0.5)
        if written != told and time.monotonic() - told_at >= 0.5:
            with open(pidfile + ".bytes", "w") as f:
                f.write(f"{written} {pictures}")
            told, told_at = written, time.monotonic()
        try:
            if master in ready:
                data = os.read(master, 65536)
                if not data:
                    break
                os.write(1, data)
                written += len(data)
                seen = tail + data
                pictures += sum(seen.count(start) for start in PICTURE_STARTS)
                tail = seen[-8:]
                pictures -= sum(tail.count(start) for start in PICTURE_STARTS)  # counted with the next read
            for fd in (0, keys):
                if fd in ready:
                    os.write(master, os.read(fd, 4096))
        except OSError:  # the command ended
            break
    os.waitpid(pid, 0)


if __name__ == "__main__":
    main()
