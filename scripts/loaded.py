"""Run a command while CPU-bound jobs load every core: ``python scripts/loaded.py [--jobs N]
[--max-s S] [--no-rtprio] -- COMMAND ...``.

The load is what a busy lab or CI machine adds: one pure-Python busy loop per core (its
own process, normal priority), started before the command and killed when it ends. Each
loop also stops by itself after ``--max-s`` seconds, so a killed parent never leaves
load behind. ``--no-rtprio`` also takes the right to real-time priority from the command
(RLIMIT_RTPRIO 0 and, for root, no CAP_SYS_NICE through ``setpriv``), as for a CI user:
its runs then go at normal priority and compete with the load. The exit status is the
command's. ``make test-loaded`` runs the test suite this way: every timing assertion in
it compares with a baseline measured in the same test, so it must pass while the cores
are busy.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import time

_LOOP = ("import time\n"
         "end = time.monotonic() + {max_s}\n"
         "x = 0\n"
         "while time.monotonic() < end:\n"
         "    for _ in range(100000):\n"
         "        x += 1\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 2,
                   help="busy loops (default: one per core)")
    p.add_argument("--max-s", type=float, default=3600.0,
                   help="each loop stops by itself after this many seconds (default 3600)")
    p.add_argument("--no-rtprio", action="store_true",
                   help="run the command without the right to real-time priority")
    p.add_argument("command", nargs=argparse.REMAINDER, help="the command to run, after --")
    a = p.parse_args(argv)
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not cmd:
        p.error("no command given (put it after --)")
    preexec = None
    if a.no_rtprio:
        def preexec():
            resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))

        if os.geteuid() == 0:
            setpriv = shutil.which("setpriv")
            if setpriv is None:
                p.error("--no-rtprio as root needs setpriv (util-linux) to drop CAP_SYS_NICE")
            cmd = [setpriv, "--inh-caps", "-sys_nice", "--bounding-set", "-sys_nice", *cmd]
    hogs = [subprocess.Popen([sys.executable, "-c", _LOOP.format(max_s=a.max_s)])
            for _ in range(max(0, a.jobs))]
    t0 = time.monotonic()
    print(f"loaded.py: {len(hogs)} CPU-bound loops running (pids "
          f"{', '.join(str(h.pid) for h in hogs)}), at most {a.max_s:g} s"
          f"{'; no real-time priority for the command' if a.no_rtprio else ''}", flush=True)
    try:
        return subprocess.call(cmd, preexec_fn=preexec)
    except KeyboardInterrupt:
        return 130
    finally:
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
        try:
            load = "load average %.1f %.1f %.1f" % os.getloadavg()
        except OSError:
            load = ""
        print(f"loaded.py: loops stopped after {time.monotonic() - t0:.0f} s; {load}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
