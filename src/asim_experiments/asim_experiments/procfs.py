"""What Linux's /proc says about a graph's processes: memory, CPU time, and which nodes share a
process. One reader for the benchmark and the soak."""
from __future__ import annotations

import os
from pathlib import Path

from asim_ros.graph import COMPOSED_PROCESS
from asim_ros.process import running

_CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def alive(pid: int) -> bool:
    """Whether process `pid` still runs (asim_ros.process.running), a zombie counting as gone:
    it has exited and only waits for its parent to read its status."""
    if not running(pid):
        return False
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:                   # reaped meanwhile
        return False
    return state != 'Z'


def command_line(pid: int) -> str:
    """The command line of process `pid` (its first 200 characters), '(gone)' once it has exited."""
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')[:200]
    except OSError:
        return '(gone)'


def processes_in_domains(domains) -> list[int]:
    """The pids of the live processes (this one aside) whose environment sets ROS_DOMAIN_ID to
    one of `domains`: what a graph started on those domains left running. Processes of other
    users, whose environment cannot be read, are not among them."""
    wanted = {f'ROS_DOMAIN_ID={d}'.encode() for d in domains}
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            env = set((entry / 'environ').read_bytes().split(b'\0'))
        except OSError:
            continue
        if env & wanted and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def status_mb(pid: int, field: str) -> float:
    """A memory field of /proc/PID/status (VmRSS: resident now, VmHWM: peak resident), MB; NaN
    once the process is gone or when the field is missing."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith(f'{field}:'):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return float('nan')


def _stat_cpu_seconds(stat_path: str) -> float:
    # Fields after the command name (which may contain spaces): utime and stime are the 12th
    # and 13th, in clock ticks.
    fields = Path(stat_path).read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system, s) a running process has used, all its threads together."""
    return _stat_cpu_seconds(f'/proc/{pid}/stat')


def thread_cpu_seconds(pid: int) -> dict[int, float]:
    """CPU time (s) of each live thread of a running process, by thread id."""
    out = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            out[int(tid)] = _stat_cpu_seconds(f'/proc/{pid}/task/{tid}/stat')
        except (FileNotFoundError, ProcessLookupError):
            pass    # the thread ended meanwhile
    return out


def graph_processes(node_pids: dict[str, int]) -> dict[str, int]:
    """{process: pid} from the graph's {node: pid}: the nodes that share a process (the composed
    control chain) are one process, named as the launcher names it (COMPOSED_PROCESS)."""
    names: dict[int, list[str]] = {}
    for name, pid in node_pids.items():
        names.setdefault(pid, []).append(name)
    return {(COMPOSED_PROCESS if len(group) > 1 else group[0]): pid for pid, group in names.items()}
