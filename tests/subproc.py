"""Child processes of the tests (the command line, crash-prone cases), with
one known flake of the sanitizer runtime handled.

Under `make test-asan` the environment passes on, so a child is sanitized
too. LeakSanitizer's leak check at a child's exit can itself crash
("Tracer caught signal 11 ... LeakSanitizer has encountered a fatal
error"), a bug of the sanitizer runtime's thread-suspending tracer rather
than of the code under test (google/sanitizers#1353). It depends on the
memory layout, not on what the child did: here a bench subprocess hit it
whenever an unrelated folder existed in the repository root. When a
child's sanitizer log holds that fatal error and no report of its own (no
"ERROR: AddressSanitizer", no detected leaks), the child is run once more
with detect_leaks=0. ASan and UBSan stay on, and the in-process suite
still checks leaks. The crashed log is renamed *.lsan-tracer-crash and a
note goes to stderr, so nothing is hidden.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

TRACER_CRASH = "LeakSanitizer has encountered a fatal error"
OWN_REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error")


def _log_base(env):
    m = re.search(r"(?:^|:)log_path=([^:]+)", env.get("ASAN_OPTIONS", ""))
    return m.group(1) if m else None


def _once(cmd, env, cwd, timeout, text, input):
    with subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.PIPE if input is not None else None,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=text) as proc:
        try:
            out, err = proc.communicate(input, timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err), proc.pid


def run(cmd, cwd=None, env=None, timeout=None, text=True, input=None):
    """subprocess.run(cmd, capture_output=True) with the tracer flake above
    retried once without the leak check."""
    env = dict(os.environ if env is None else env)
    result, pid = _once(cmd, env, cwd, timeout, text, input)
    base = _log_base(env)
    if result.returncode == 0 or base is None:
        return result
    log = Path(f"{base}.{pid}")
    try:
        body = log.read_text(errors="replace")
    except OSError:
        return result
    if TRACER_CRASH not in body or any(s in body for s in OWN_REPORTS):
        return result
    log.rename(log.with_name(log.name + ".lsan-tracer-crash"))
    print(f"[subproc] {cmd[:4]}...: LeakSanitizer's tracer crashed at exit (sanitizer runtime bug); "
          "rerun with detect_leaks=0", file=sys.stderr)
    env["ASAN_OPTIONS"] = env["ASAN_OPTIONS"] + ":detect_leaks=0"
    result, _ = _once(cmd, env, cwd, timeout, text, input)
    return result
