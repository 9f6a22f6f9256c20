"""The streaming tracker's memory does not grow with the number of frames.

The 5,000-frame measurement is ``python -m tests.benchmarks.stream_memory --frames 5000``
(2026-12-15: heap 1.58 -> 1.65 MiB between frames 50 and 4800, slope 18 bytes/frame; RSS
269.45 -> 269.52 MiB); this runs the same measurement over 300 frames.
"""

import pytest

from tests.benchmarks.stream_memory import measure


@pytest.mark.slow
def test_memory_does_not_grow_over_a_generated_stream():
    m = measure(300, every=25, warmup=50)
    assert m["status"] == {"OK": 300}
    # Holding one frame's image pyramid per frame would add ~300 KB a frame, one frame's
    # model points ~20 KB. Measured over these 300 frames (2026-12-15): slope -135 bytes per
    # frame (noise), heap range 88 KB.
    assert m["heap_slope_bytes_per_frame"] < 1000
    assert m["heap_bytes"].max() - m["heap_bytes"].min() < 1_000_000
