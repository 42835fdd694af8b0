"""Tests of mgbt.sim (synthetic scenes, rendering, the judge)."""
