"""``make explore``: the explorer (``notebooks/explore.py``) served as a page by Voilà.

The percent-format source is converted (jupytext) into a scratch notebook under
``reports/explore/`` each start, so nothing tracked changes; Voilà serves it on 127.0.0.1 only
(``PORT``, default 8866), without opening a browser and without showing code, and prints the
address. It runs in its own process group: Ctrl-C (or SIGTERM, or the end of make) stops the
server and its kernels, whole, so nothing is left on the port.
"""

import collections
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jupytext
import psutil

from armlib.pipeline.paths import EXPLORE, NOTEBOOKS, ROOT

SOURCE = NOTEBOOKS / "explore.py"
SCRATCH = EXPLORE / "explore.ipynb"
VOILA = Path(sys.executable).parent / "voila"


def _stop(proc: subprocess.Popen) -> None:
    """Stop Voilà and every process under it (its kernels run in sessions of their own)."""
    try:
        family = [proc.pid, *(c.pid for c in psutil.Process(proc.pid).children(recursive=True))]
    except psutil.NoSuchProcess:
        family = [proc.pid]
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        alive = []
        for pid in family:
            try:
                os.kill(pid, sig)
                alive.append(pid)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while alive and time.monotonic() < deadline:
            alive = [p for p in alive if psutil.pid_exists(p)
                     and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
            proc.poll()
            time.sleep(0.1)
        if not alive:
            return


def main() -> int:
    SCRATCH.parent.mkdir(parents=True, exist_ok=True)
    jupytext.write(jupytext.read(SOURCE), SCRATCH)
    port = os.environ.get("PORT", "8866")
    argv = [str(VOILA), str(SCRATCH), "--no-browser", "--Voila.ip=127.0.0.1",
            f"--Voila.port={port}", "--Voila.port_retries=0", "--strip_sources=True",
            "--VoilaConfiguration.file_allowlist=[]"]
    print(f"[explore] serving {SOURCE.relative_to(ROOT)} (as {SCRATCH.relative_to(ROOT)}): open "
          f"http://127.0.0.1:{port}/  (Ctrl-C stops the server and its kernel)", flush=True)
    proc = subprocess.Popen(argv, cwd=SCRATCH.parent, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def stop(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)  # also when started with SIGINT ignored (a background job)
    log: collections.deque[str] = collections.deque(maxlen=20)
    try:
        for line in proc.stderr:  # Voilà's log: only its errors are shown
            log.append(line.rstrip())
            if any(w in line for w in ("ERROR", "Error", "Traceback", "already in use")):
                print(f"[explore] {line.rstrip()}", flush=True)
        code = proc.wait()
        if code:
            print("\n".join(f"[explore] {line}" for line in log), flush=True)
            print(f"[explore] voila exited with code {code}", flush=True)
        return code
    except KeyboardInterrupt:
        return 0
    finally:
        _stop(proc)
        print("[explore] server stopped", flush=True)


if __name__ == "__main__":
    sys.exit(main())
