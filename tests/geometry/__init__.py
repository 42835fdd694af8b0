"""Tests of mgbt.geometry."""
