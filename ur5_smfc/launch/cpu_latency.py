"""A PM QoS request on the CPUs' wake-up latency, held for the duration of a real-time run.

Linux lets a process bound the exit latency of the CPU idle states the kernel may use by
writing a 32-bit number of microseconds to ``/dev/cpu_dma_latency`` and keeping the file
open (the request ends when it is closed, so it cannot outlive the process). With 0 the
CPUs poll instead of entering an idle state. This is what ``cyclictest`` does for the
duration of a latency measurement, and what real-time guides for ros2_control recommend.
On this VM the idle state is a halt of the virtual CPU, whose wake-ups are slow and
uneven; measured, a bare 1 kHz sleep loop: p99 wake delay 691 us without the request,
139 us with it; an rclpy ping-pong round trip: median 371 us without, 225 us with.

The request is system-wide, so everything measured in the same run (the stack and the
sleep-loop baseline) meets the same machine. It needs root (or write access to the
device); where it is refused the run goes on without it and says so.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from types import TracebackType

__all__ = ["CPU_DMA_LATENCY", "CpuLatencyRequest"]

CPU_DMA_LATENCY = Path("/dev/cpu_dma_latency")


class CpuLatencyRequest:
    """``with CpuLatencyRequest(0) as request:`` holds the request; ``request.held`` tells
    whether the kernel took it, ``request.refusal`` why not."""

    def __init__(self, max_latency_us: int = 0, device: Path = CPU_DMA_LATENCY) -> None:
        """A request for CPU wake-up latencies of at most ``max_latency_us`` [us] (>= 0)."""
        if isinstance(max_latency_us, bool) or not isinstance(max_latency_us, int) or max_latency_us < 0:
            raise ValueError(f"max_latency_us must be an integer >= 0, got {max_latency_us!r}")
        self.max_latency_us = max_latency_us
        self.device = Path(device)
        self.refusal = ""
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """True while the request is in force."""
        return self._fd is not None

    def acquire(self) -> bool:
        """Open the device and write the request; False (and ``refusal``) if refused."""
        if self._fd is not None:
            return True
        try:
            fd = os.open(self.device, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as err:
            self.refusal = f"{self.device}: {err.strerror}"
            return False
        try:
            os.write(fd, struct.pack("=i", self.max_latency_us))
        except OSError as err:
            os.close(fd)
            self.refusal = f"{self.device}: {err.strerror}"
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        """End the request (close the device)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyRequest:
        """Acquire (never raises: see ``held``)."""
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Release."""
        self.release()
