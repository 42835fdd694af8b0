"""Tests of mgbt.executive (the behaviour tree, its leaves, the runner)."""
