"""Speed benchmarks: each module's ``bench(quick)`` returns the rows ``carnav bench`` prints."""
