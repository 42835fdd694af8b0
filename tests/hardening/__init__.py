"""Bad input, determinism, long runs and fuzzing across every entry point."""
