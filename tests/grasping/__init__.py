"""Tests of mgbt.grasping."""
