"""Process control for ROS-mode runs (``lanefollow trial --ros``, ``lanefollow bench-latency``), without rospy.

A private ROS master on a free port (:func:`free_port`, :func:`master_uri`, :func:`wait_for_master`), an
environment in which ``roslaunch lane_following ...`` works (:func:`ros_environment`), and
:class:`ManagedProcess`: a child in its own process group, stopped by SIGINT, then SIGTERM, then SIGKILL, so
that no roslaunch / rosbag / master outlives the run.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from typing import IO, Any, Dict, List, Mapping, Optional, Sequence

from lane_following.evaluation.attempt import TrialError


class RosModeError(TrialError):
    """ROS mode cannot run or went wrong: no workspace, a process died, nothing was published, a bad bag."""



def free_port() -> int:
    """A TCP port free on localhost now (for a private ROS master)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _repo_root() -> str:
    # realpath: the repository itself, not the catkin workspace's link to it (.ws/src/lane_following)
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))))


def ros_environment(base: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
    """An environment in which ``roslaunch lane_following ...`` works.

    ``base`` (default ``os.environ``) when its ``ROS_PACKAGE_PATH`` already leads to lane_following; else the
    repository's catkin workspace (``.ws/devel/setup.bash``) sourced over it, the venv first on ``PATH``.

    Raises:
        RosModeError: no workspace is built.
    """
    env = dict(os.environ if base is None else base)
    for d in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if d and (os.path.isfile(os.path.join(d, "lane_following", "package.xml"))
                  or os.path.isfile(os.path.join(d, "package.xml")) and os.path.basename(d) == "lane_following"):
            return env
    repo = _repo_root()
    setup = os.path.join(repo, ".ws", "devel", "setup.bash")
    if not os.path.isfile(setup):
        raise RosModeError("no catkin workspace at %s: run bash %s/scripts/setup.sh" % (setup, repo))
    try:
        out = subprocess.check_output(["bash", "-c", 'source "$0" >/dev/null 2>&1; env -0', setup], env=env,
                                      stderr=subprocess.DEVNULL, timeout=60)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise RosModeError("sourcing %s failed: %s" % (setup, exc)) from None
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    venv_bin = os.path.join(repo, ".venv", "bin")
    if os.path.isdir(venv_bin):
        env["PATH"] = venv_bin + os.pathsep + env.get("PATH", "")
    return env


def master_uri(port: int) -> str:
    """The URI of a ROS master on localhost at ``port``."""
    return "http://127.0.0.1:%d" % int(port)


def wait_for_master(uri: str, timeout: float = 30.0, alive: Optional["ManagedProcess"] = None) -> None:
    """Block until the ROS master at ``uri`` answers.

    Raises:
        RosModeError: it does not within ``timeout`` s, or ``alive`` exited meanwhile.
    """
    import xmlrpc.client

    deadline = time.monotonic() + timeout
    while True:
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getPid("/lanefollow")
            if code == 1:
                return
        except OSError:
            pass
        if alive is not None and alive.poll() is not None:
            raise RosModeError("%s exited with code %s before the master came up (log: %s)"
                               % (alive.name, alive.poll(), alive.log_path))
        if time.monotonic() > deadline:
            raise RosModeError("no ROS master at %s after %.0f s" % (uri, timeout))
        time.sleep(0.2)


def _child_setup(libc: Any) -> Any:
    """The ``preexec_fn`` of a managed child: its own session, default signals, SIGTERM when the runner dies.

    A new session: a Ctrl-C on the terminal reaches the runner only, which then stops the children in order
    (the recorder must close its bag).  SIGINT and SIGTERM back to their defaults: a runner started in the
    background of a non-interactive shell has SIGINT ignored, which a child would inherit and then ignore the
    SIGINT that :meth:`ManagedProcess.stop` sends.  ``PR_SET_PDEATHSIG``: a child must not outlive a runner
    killed without cleanup (SIGKILL).  The libc functions are resolved in the parent, so the child (forked
    from a process that may run rospy threads) only makes system calls before exec.
    """

    def setup() -> None:  # pragma: no cover - runs in the child between fork and exec
        os.setsid()
        if libc is not None:
            libc.signal(int(signal.SIGINT), 0)  # SIG_DFL
            libc.signal(int(signal.SIGTERM), 0)
            libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG = 1

    return setup


def _libc() -> Any:
    try:
        import ctypes

        lib = ctypes.CDLL(None, use_errno=True)
        lib.signal, lib.prctl  # noqa: B018 - resolve both now, not in the child
        return lib
    except (OSError, AttributeError):  # not Linux / glibc: no parent-death signal, cleanup still runs
        return None


def group_members(pgid: int) -> List[int]:
    """Pids of the live (not zombie) processes of process group ``pgid``, from ``/proc`` (Linux)."""
    pids: List[int] = []
    try:
        entries = os.listdir("/proc")
    except OSError:  # pragma: no cover - no procfs
        return pids
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open("/proc/%s/stat" % name) as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[0] != "Z" and int(fields[2]) == pgid:
            pids.append(int(name))
    return pids


class ManagedProcess:
    """A child process in its own process group (roscore, roslaunch, rosbag record) that is always reaped.

    :meth:`stop` sends SIGINT to the whole group (roslaunch and rosbag shut down cleanly on it: nodes get their
    shutdown hooks, the bag is closed and indexed), then SIGTERM, then SIGKILL, waiting between them.
    """

    def __init__(self, name: str, argv: Sequence[str], env: Mapping[str, str], log_path: Optional[str] = None,
                 cwd: Optional[str] = None) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = log_path
        self._log: Optional[IO[bytes]] = open(log_path, "wb") if log_path else None
        self.proc = subprocess.Popen(self.argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                     stdout=self._log if self._log else subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                     preexec_fn=_child_setup(_libc()))

    @property
    def pid(self) -> int:
        return int(self.proc.pid)

    def poll(self) -> Optional[int]:
        return self.proc.poll()

    def wait(self, timeout: float) -> Optional[int]:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float = 15.0) -> Optional[int]:
        """Stop the whole group; returns the leader's exit code.

        SIGINT, then after ``grace_s`` SIGTERM, then after 5 s SIGKILL; between them it waits for every member
        of the group, not only the leader (a wrapper may exit while its child is still closing a bag, and
        roslaunch's nodes may outlive it).
        """
        try:
            pgid = self.proc.pid
            for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
                if self.proc.poll() is not None and not group_members(pgid):
                    break
                try:
                    os.killpg(pgid, sig)
                except ProcessLookupError:
                    break
                deadline = time.monotonic() + wait_s
                while time.monotonic() < deadline:
                    self.wait(0.05)
                    if self.proc.poll() is not None and not group_members(pgid):
                        break
            return self.proc.poll()
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None

    def log_tail(self, n_chars: int = 2000) -> str:
        if not self.log_path or not os.path.isfile(self.log_path):
            return ""
        with open(self.log_path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - n_chars))
            return fh.read().decode("utf-8", "replace")


__all__ = ["ManagedProcess", "RosModeError", "free_port", "group_members", "master_uri", "ros_environment",
           "wait_for_master"]
