"""How much memory this process may still allocate (`available_memory`): the machine's available memory,
bounded by the process's own address-space limit (RLIMIT_AS) and its cgroup's memory limit, so that the size
guards (realizations/size.py, plant and graph file caps, output-feedback synthesis) refuse by estimate under
`ulimit -v` or in a container instead of ending in a MemoryError or the OOM killer. Standard library only."""

from __future__ import annotations

import os

__all__ = ["available_memory", "cgroup_headroom"]


def available_memory() -> int:
    """Bytes this process may still allocate: the least of the machine's available memory (MemAvailable,
    or physical memory if unknown), the headroom under its own address-space limit (RLIMIT_AS minus
    the address space in use) and the headroom under its cgroup's memory limit (v2 memory.max, v1
    memory.limit_in_bytes, minus the group's usage). A refusal by estimate then fires under `ulimit -v`
    or in a container instead of a MemoryError or the OOM killer."""
    free = _machine_memory()
    for headroom in (_rlimit_headroom(), cgroup_headroom()):
        if headroom is not None:
            free = min(free, headroom)
    return max(0, int(free))


def _machine_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


# a limit at or above this is "unlimited" (cgroup v1 writes 2^63 rounded down to a page)
_NO_LIMIT = 2**60


def _rlimit_headroom() -> int | None:
    """RLIMIT_AS (soft) minus this process's address space now (VmSize), or None when unlimited."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError, AttributeError):
        return None
    if soft == resource.RLIM_INFINITY or soft < 0 or soft >= _NO_LIMIT:
        return None
    return max(0, int(soft) - _status_bytes("VmSize:"))


def _status_bytes(key: str) -> int:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def cgroup_headroom(root: str = "/sys/fs/cgroup", membership: str = "/proc/self/cgroup") -> int | None:
    """The memory this process's cgroup may still use (limit minus usage), or None without a limit:
    cgroup v2 (`memory.max`, `memory.current` in the group's folder under `root`) or v1
    (`memory.limit_in_bytes`, `memory.usage_in_bytes` under `root`/memory). In a container the group's
    own path is often not mounted; then the files at the mount's top (the container's group) count."""
    try:
        with open(membership) as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    best = None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, path = parts
        path = path.lstrip("/")
        if controllers == "":      # v2: "0::/path"
            folders, files = [os.path.join(root, path), root], ("memory.max", "memory.current")
        elif "memory" in controllers.split(","):
            base = os.path.join(root, "memory")
            folders, files = [os.path.join(base, path), base], ("memory.limit_in_bytes", "memory.usage_in_bytes")
        else:
            continue
        for folder in dict.fromkeys(folders):
            limit = _read_bytes(os.path.join(folder, files[0]))
            if limit is None:
                continue
            if limit < _NO_LIMIT:
                used = _read_bytes(os.path.join(folder, files[1])) or 0
                room = max(0, limit - used)
                best = room if best is None else min(best, room)
            break
    return best


def _read_bytes(path: str) -> int | None:
    """An integer file of the cgroup tree ("max" reads as no limit); None when missing or unreadable."""
    try:
        with open(path) as fh:
            text = fh.read().strip()
    except OSError:
        return None
    if text == "max":
        return _NO_LIMIT
    try:
        return int(text)
    except ValueError:
        return None
