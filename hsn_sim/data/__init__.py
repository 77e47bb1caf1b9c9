"""Motion-capture datasets: import, cache, windows and splits, download."""
