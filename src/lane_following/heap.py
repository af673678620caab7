"""glibc's allocator thresholds: large arrays from the heap, not a fresh ``mmap`` each (ROS-free).

Image processing allocates and frees arrays of 0.1-1 MB many times a frame. Above glibc's ``mmap``
threshold each one is a new mapping whose pages fault in as they are first written, and is unmapped
again when freed. glibc raises that threshold by itself after the first large frees (its dynamic
threshold) unless ``M_TRIM_THRESHOLD`` or ``M_MMAP_THRESHOLD`` is set explicitly: Dask's nanny starts its
workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which pins the threshold at 128 kB, and a lock-step trial
there took 2.5x the time it takes in a local pool process (one 1-lap K-Means trial, measured on the 2-core
machine: 15 s against 6 s wall, 25 against 10.5 s CPU); with :func:`keep_large_allocations_on_the_heap`
called in the worker 6.9-7.6 s.
"""
from __future__ import annotations

#: glibc ``mallopt`` parameters (malloc.h) and the values :func:`keep_large_allocations_on_the_heap` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 * 2 ** 20  # glibc's largest allowed value on 64-bit; above rospy's 16 MB receive size
TRIM_THRESHOLD_BYTES = 64 * 2 ** 20


def keep_large_allocations_on_the_heap() -> bool:
    """Serve allocations up to 32 MB from the heap instead of a fresh ``mmap`` each (glibc only).

    rospy receives a subscription in ``sock.recv(buff_size)`` calls, and the image nodes use
    ``buff_size=2 ** 24`` so that one call takes every frame waiting in the socket (the newest one is
    processed, not a backlog). CPython allocates the full 16 MB for each call and shrinks it to the
    ~64 kB that arrived; above glibc's default 128 kB threshold that is a new ``mmap`` each time, whose
    pages fault in as the kernel copies into them: 66 us for a 64 kB chunk against 7.7 us from the heap
    (measured here), about 14 chunks for a 640x480 bgr8 frame, so ~0.8 ms of CPU a frame in the
    preprocessor (2.5 % of a core at 30 Hz) spent on page faults. With the thresholds raised the freed
    block is reused; the price is that up to ``TRIM_THRESHOLD_BYTES`` of freed heap stay mapped. The
    study's workers (a local pool or Dask's, see the module docstring) call it too.

    Returns:
        True if glibc accepted both settings (False elsewhere: nothing changed).
    """
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
            libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    except (OSError, AttributeError):
        return False
