"""One FMU in this process: loading and calling it, pythonfmu's modules, the extraction cache."""
