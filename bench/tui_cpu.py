"""The TUI's CPU use as a person sees it: `avatar tui` in tmux at 160x50 with half-block
graphics, the TUI process's CPU time read from /proc (all its threads, the OpenGL
renderer's included) while it

    playing   the Synthesis screen plays a random walk (the first screen on the sample archive)
    covered   the help screen is open over the playing walk
    archive   the Archive screen is in front, the walk behind it
    paused    back on Synthesis, paused (space)

Targets (docs/benchmarks.md, "TUI CPU"): playing <= 40% of a core; covered, archive and
paused <= 5%. Beside each figure: the bytes a second the TUI wrote to its terminal (tmux
pipe-pane), which is also what an SSH link carries. With `--against REV` the same is
measured for the tree of git revision REV (e.g. the commit before the change), alternating
with this tree, so that both see the same machine load; the ratios are this tree's figures
over REV's. Under load a tree that cannot keep up draws fewer frames (less CPU, fewer bytes).

The archive is a temporary copy of the sample archive, indexed first (`avatar daemon
--once`), and the TUI runs with `--no-daemon` so that no ingest competes with it. The
default database is built by the TUI at its first start, before the measurement.

`--terminal xterm-sixel` or `--terminal kitty`: the same states in a real terminal under
Xvfb (the tests' tests/xvfb_support.py), xterm in VT340 mode drawing sixel or kitty drawing
its graphics, at 110x36 (xterm) / 900x640 px (kitty); keys go in through tests/pty_keys.py
(xterm ignores synthetic X events), which also counts the bytes. The terminal's own CPU is
not counted.
    python bench/tui_cpu.py [--against REV] [--seconds 8] [--rounds 1] [--terminal tmux|xterm-sixel|kitty]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TMUX = shutil.which("tmux")
HZ = os.sysconf("SC_CLK_TCK")
SIZE = (160, 50)
STATES = ("playing", "covered", "archive", "paused")
TARGETS = {"playing": 0.40, "covered": 0.05, "archive": 0.05, "paused": 0.05}


def tmux(sock: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([TMUX, "-L", sock, *args], capture_output=True, text=True, check=check)


def screen(sock: str) -> str:
    return tmux(sock, "capture-pane", "-p", "-t", "avatar", check=False).stdout


def cpu_seconds(pid: int) -> float:
    """utime + stime of the process (all threads), in seconds."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / HZ


def cpu_share(pid: int, seconds: float, output: Path, written=None) -> tuple[float, float]:
    """The process's CPU share over `seconds`, and the bytes a second it wrote to the terminal
    (the size of `output`, or what `written()` says)."""
    written = written or (lambda: output.stat().st_size)
    c0, b0, t0 = cpu_seconds(pid), written(), time.monotonic()
    time.sleep(seconds)
    dt = time.monotonic() - t0
    return (cpu_seconds(pid) - c0) / dt, (written() - b0) / dt


def wait_for(predicate, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return predicate()


def keys(sock: str, *names: str) -> None:
    tmux(sock, "send-keys", "-t", "avatar", *names)


RUNS = iter(range(1_000_000))


def measure(tree: Path, archive: Path, seconds: float) -> dict[str, tuple[float, float]]:
    """One run of the TUI from `tree`: the CPU share and terminal bytes a second in each state."""
    sock = f"avatar-bench-{os.getpid()}-{next(RUNS)}"
    output = archive.parent / f"{sock}.out"
    env = "COLORTERM=truecolor TERM=xterm-256color PYOPENGL_PLATFORM=egl"
    # stderr is Textual's terminal: never redirected
    cmd = f"cd {tree} && exec env {env} {sys.executable} -m avatar tui {archive} --graphics halfblock --no-daemon"
    tmux(sock, "-f", "/dev/null", "new-session", "-d", "-s", "avatar", "-x", str(SIZE[0]), "-y", str(SIZE[1]), cmd)
    out: dict[str, tuple[float, float]] = {}
    try:
        pid = int(tmux(sock, "display-message", "-p", "-t", "avatar", "#{pane_pid}").stdout.strip())
        tmux(sock, "pipe-pane", "-o", "-t", "avatar", f"cat >> {output}")  # what the TUI writes to its terminal
        output.touch()
        if not wait_for(lambda: "▶ frame" in screen(sock), 180):
            raise SystemExit(f"the walk did not start playing:\n{screen(sock)}")
        time.sleep(3)  # the first frames, the renderer warmed up
        out["playing"] = cpu_share(pid, seconds, output)
        keys(sock, "?")
        wait_for(lambda: "Help" in screen(sock) and "choice mode" in screen(sock), 20)
        time.sleep(1)
        out["covered"] = cpu_share(pid, seconds, output)
        keys(sock, "Escape")
        time.sleep(1)
        keys(sock, "a")
        wait_for(lambda: "clip" in screen(sock) and "status" in screen(sock), 20)
        time.sleep(1)
        out["archive"] = cpu_share(pid, seconds, output)
        keys(sock, "s")
        wait_for(lambda: "▶ frame" in screen(sock), 20)
        keys(sock, "space")
        if not wait_for(lambda: "⏸ frame" in screen(sock), 20):
            raise SystemExit(f"could not pause:\n{screen(sock)}")
        time.sleep(1)
        out["paused"] = cpu_share(pid, seconds, output)
    finally:
        tmux(sock, "kill-server", check=False)
    return out


def measure_in_x(tree: Path, archive: Path, seconds: float, terminal: str) -> dict[str, tuple[float, ...]]:
    """One run of the TUI from `tree` in a real terminal under Xvfb."""
    sys.path.insert(0, str(ROOT / "tests"))
    from xvfb_support import Display

    work = archive.parent / f"x-{next(RUNS)}"
    work.mkdir()
    keys, pidfile = work / "keys", work / "pid"
    os.mkfifo(keys)
    graphics = "sixel" if terminal == "xterm-sixel" else "kitty"
    tui = f"cd {tree} && exec {sys.executable} -m avatar tui {archive} --graphics {graphics} --no-daemon"
    command = [sys.executable, str(ROOT / "tests" / "pty_keys.py"), str(keys), str(pidfile), "--", "sh", "-c", tui]

    def press(text: str) -> None:
        fd = os.open(keys, os.O_WRONLY)
        try:
            os.write(fd, text.encode())
        finally:
            os.close(fd)

    out: dict[str, tuple[float, ...]] = {}
    with Display(log=work / "terminal.log") as d:
        if terminal == "xterm-sixel":
            d.xterm(command, log_stderr=False, AVATAR_CONFIG_DIR=str(work))
        else:
            d.kitty(command, log_stderr=False, AVATAR_CONFIG_DIR=str(work))
        if not wait_for(lambda: pidfile.is_file() and pidfile.read_text().strip(), 30):
            raise SystemExit(f"the TUI did not start in {terminal}: {d.log_tail()}")
        pid = int(pidfile.read_text())
        counted = Path(f"{pidfile}.bytes")

        def counts() -> tuple[int, int]:  # bytes written, pictures begun (tests/pty_keys.py)
            try:
                b, n = counted.read_text().split()
                return int(b), int(n)
            except (OSError, ValueError):
                return 0, 0

        def share() -> tuple[float, float, float]:
            """CPU share, bytes a second and pictures a second."""
            n0, t0 = counts()[1], time.monotonic()
            cpu, rate = cpu_share(pid, seconds, counted, lambda: counts()[0])
            return cpu, rate, (counts()[1] - n0) / (time.monotonic() - t0)

        def playing() -> None:  # new pictures arrive (a busy machine takes its time)
            n = counts()[1]
            if not wait_for(lambda: counts()[1] >= n + 5, 180):
                raise SystemExit(f"no pictures in {terminal}: {d.log_tail()}")

        def still() -> None:  # no new picture for 1.5 s
            last = [counts()[1], time.monotonic()]

            # (a picture still on its way when the key arrived is not counted in the next state)
            def quiet() -> bool:
                n = counts()[1]
                if n != last[0]:
                    last[:] = [n, time.monotonic()]
                return time.monotonic() - last[1] >= 1.5

            wait_for(quiet, 60)

        playing()
        time.sleep(2)  # the renderer warmed up
        out["playing"] = share()
        press("?")
        still()
        out["covered"] = share()
        press("\x1b")
        time.sleep(1)
        press("a")
        still()
        out["archive"] = share()
        press("s")
        playing()
        press(" ")
        still()
        out["paused"] = share()
    return out


def tree_of(rev: str, into: Path) -> Path:
    """The source tree of git revision `rev` (extracted with git archive; same venv)."""
    into.mkdir(parents=True)
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=data, check=True)
    return into


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", metavar="REV", help="also measure this git revision's tree, for before/after ratios")
    ap.add_argument("--seconds", type=float, default=8.0, help="seconds measured per state (default 8)")
    ap.add_argument("--rounds", type=int, default=1, help="alternating rounds (default 1)")
    ap.add_argument("--terminal", choices=("tmux", "xterm-sixel", "kitty"), default="tmux", help="where (default tmux)")
    args = ap.parse_args()
    if args.terminal == "tmux" and TMUX is None:
        raise SystemExit("tui_cpu: needs tmux")
    with tempfile.TemporaryDirectory(prefix="avatar-tui-cpu-") as tmp:
        archive = Path(tmp) / "archive"
        shutil.copytree(ROOT / "archive", archive, ignore=shutil.ignore_patterns(".avatar"))
        subprocess.run(
            [sys.executable, "-m", "avatar", "daemon", str(archive), "--once", "--no-thumbnails"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        )
        trees = {"this tree": ROOT}
        if args.against:
            trees = {args.against: tree_of(args.against, Path(tmp) / "before"), **trees}
        results: dict[str, list[dict[str, tuple[float, ...]]]] = {name: [] for name in trees}
        where = f"{SIZE[0]}x{SIZE[1]} half-block in tmux" if args.terminal == "tmux" else args.terminal
        print(
            f"TUI CPU, {where}, {args.seconds:g} s per state; "
            f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus"
        )
        for r in range(args.rounds):
            for name, tree in trees.items():
                got: dict[str, tuple[float, ...]]
                if args.terminal == "tmux":
                    got = dict(measure(tree, archive, args.seconds))
                else:
                    got = measure_in_x(tree, archive, args.seconds, args.terminal)
                results[name].append(got)
                figures = "  ".join(f"{s} {got[s][0]:.0%} ({got[s][1] / 1e3:.0f} kB/s)" for s in STATES)
                if len(got["playing"]) > 2:  # a real terminal: pictures a second, CPU per picture
                    cpu, _, pictures = got["playing"]
                    figures += (
                        f"   playing: {pictures:.1f} pictures/s, {1e3 * cpu / max(pictures, 1e-9):.1f} ms CPU each"
                    )
                print(f"  round {r + 1} {name:>10}: {figures}   (load {os.getloadavg()[0]:.1f})")
        mean = {name: {s: sum(g[s][0] for g in runs) / len(runs) for s in STATES} for name, runs in results.items()}
        rate = {name: {s: sum(g[s][1] for g in runs) / len(runs) for s in STATES} for name, runs in results.items()}
        print("mean, % of one core (terminal output):")
        for name, m in mean.items():
            print(f"  {name:>10}: " + "  ".join(f"{s} {m[s]:.0%} ({rate[name][s] / 1e3:.0f} kB/s)" for s in STATES))
        now = mean["this tree"]
        targets = TARGETS if args.terminal == "tmux" else {**TARGETS, "paused": 0.01}  # issue 24: 0-1% paused
        print(
            "targets: "
            + "  ".join(f"{s} {'ok' if now[s] <= targets[s] else 'MISSED'} (<= {targets[s]:.0%})" for s in STATES)
        )
        if args.against:
            before = mean[args.against]
            print(
                "this tree / "
                + args.against
                + ": "
                + "  ".join(f"{s} {now[s] / before[s]:.2f}" if before[s] else f"{s} -" for s in STATES)
            )


if __name__ == "__main__":
    main()
