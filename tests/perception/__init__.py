"""Tests of mgbt.perception (the detector, its data, training, evaluation)."""
